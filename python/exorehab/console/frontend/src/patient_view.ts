// The patient's screen: a large, high-contrast scene of the exercise, readable
// from 2 m. For a path exercise, a tube along the path, the moving target (the
// green ball) and the patient's hand (a bright ball with a short trail); for a
// joint exercise, the arm's silhouette and the reference posture as a green
// ghost. A score, the repetitions left, a line of encouragement, and the
// session's state when it is paused, ended or stopped for safety.

import * as THREE from 'three';
import { ExoScene, GHOST_ARM, StickArm, TrailedBall, boundsOf, fetchUrdf, pathTube, planeNormal } from './scene';
import type { StickStyle } from './scene';
import { LiveSocket, wsUrl } from './socket';
import type { CycleMsg, HelloMsg, LiveMsg } from './socket';

const BACKGROUND = 0x05070d;
// The arm's tip is the patient's hand: the same bright yellow as the hand's ball.
const PATIENT_ARM: StickStyle = { link: 0xe8edf5, joint: 0x5aa2ff, hand: 0xffd21f, opacity: 1, radius: 0.026 };
const PATIENT_GHOST: StickStyle = { ...GHOST_ARM, radius: 0.03, opacity: 0.32 };
/** The camera looks over the patient's right shoulder: from behind (−x), a little right (−y) and above. */
const VIEW_DIR = new THREE.Vector3(-1.0, -0.35, 0.75);

const root = document.getElementById('patient-view') as HTMLElement;
const $ = (id: string) => document.getElementById(id);
const el = {
  canvas: $('scene') as HTMLCanvasElement | null,
  score: $('score'),
  repsLeft: $('reps-left'),
  encourage: $('encourage'),
  status: $('pv-status'),
};

function setText(node: HTMLElement | null, text: string): void {
  if (node && node.textContent !== text) node.textContent = text;
}

let cyclesPending = 0;
let cyclesDrawn = 0;
document.body.dataset.frames = '0';

let view: ExoScene | null = null;
try {
  if (el.canvas) {
    view = new ExoScene(el.canvas, {
      background: BACKGROUND,
      orbit: false,
      grid: false,
      onRender: () => {
        if (cyclesPending) {
          cyclesDrawn += cyclesPending;
          cyclesPending = 0;
          document.body.dataset.frames = String(cyclesDrawn);
        }
      },
    });
  }
} catch (err) {
  console.error('patient view: no 3D', err);
}

const target = new TrailedBall(0x22ee66, 0.036, BACKGROUND, 0);
const hand = new TrailedBall(0xffd21f, 0.03, BACKGROUND, 30);
view?.scene.add(target.group, hand.group);

let hello: HelloMsg | null = null;
let arm: StickArm | null = null;
let ghost: StickArm | null = null;
let tube: THREE.Mesh | null = null;
let urdfFor = '';
let lastCycle: CycleMsg | null = null;

function isPathExercise(h: HelloMsg | null): boolean {
  return !!h && Array.isArray(h.path) && h.path.length > 1;
}

function setupPath(h: HelloMsg): void {
  if (!view) return;
  if (tube) {
    tube.removeFromParent();
    tube.geometry.dispose();
    (tube.material as THREE.Material).dispose();
    tube = null;
  }
  if (isPathExercise(h)) {
    tube = pathTube(h.path!, 0.011, 0x9fd0ff, 0.9);
    if (tube) view.scene.add(tube);
    const pts = h.path!.map((p) => new THREE.Vector3(p[0], p[1], p[2]));
    const { center, radius } = boundsOf(pts);
    view.frame(center, radius + 0.06, pathViewDir(pts));
  }
}

/**
 * Faces a planar path (a circle in the frontal plane is seen round, not edge
 * on), from the patient's side of that plane, tilted a little towards the
 * over-the-shoulder view for depth; a path along a line takes that view as is.
 */
function pathViewDir(pts: THREE.Vector3[]): THREE.Vector3 {
  const base = VIEW_DIR.clone().normalize();
  const normal = planeNormal(pts);
  if (!normal) return base;
  if (normal.dot(base) < 0) normal.negate();
  return normal.multiplyScalar(0.8).addScaledVector(base, 0.2).normalize();
}

async function setupArm(h: HelloMsg): Promise<void> {
  if (!view) return;
  // The arm is drawn for joint (and active) exercises; a path exercise shows the path alone.
  if (isPathExercise(h)) {
    arm?.group.removeFromParent();
    ghost?.group.removeFromParent();
    return;
  }
  if (urdfFor !== h.urdf_url) {
    urdfFor = h.urdf_url;
    try {
      const text = await fetchUrdf(h.urdf_url);
      arm?.dispose();
      ghost?.dispose();
      arm = new StickArm(text, PATIENT_ARM);
      ghost = new StickArm(text, PATIENT_GHOST);
    } catch (err) {
      urdfFor = '';
      console.error('patient view: URDF', err);
      return;
    }
  }
  if (!arm || !ghost) return;
  view.scene.add(ghost.group, arm.group);
  const s = arm.shoulder.getWorldPosition(new THREE.Vector3());
  const r = arm.reach;
  // The arm's workspace in front of and below the shoulder.
  view.frame(new THREE.Vector3(s.x + 0.3 * r, s.y, s.z - 0.3 * r), 0.65 * r, VIEW_DIR);
  drawnKey = '';
  if (lastCycle) drawCycle(lastCycle);
}

let drawnKey = '';

function drawCycle(c: CycleMsg): void {
  // Nothing moved (paused, stopped): nothing to draw.
  const key = JSON.stringify([c.q, c.q_des, c.hand, c.hand_des]);
  if (key === drawnKey) return;
  drawnKey = key;
  const names = hello?.joint_names ?? [];
  if (arm && arm.group.parent && c.q) arm.setPose(names, c.q);
  if (ghost && ghost.group.parent && c.q_des) ghost.setPose(names, c.q_des);
  target.set(c.hand_des);
  // Without a measured hand position, the arm's end effector stands for it.
  hand.set(c.hand ?? (arm && arm.group.parent ? arm.tipPosition() : null));
  view?.invalidate();
}

// ---------------------------------------------------------------- text

const status = { status: '', mode: '', fault: null as string | null, paused: false, ended: false, connected: true };
let encourageUntil = 0;
let encourageText = '';

function encouragement(c: CycleMsg, now: number): string {
  if (c.mode === 'ramp_in') return 'Get ready…';
  if (c.mode === 'ramp_out') return 'Well done!';
  const follow = hello && !isPathExercise(hello) && !c.hand_des ? 'Match the green arm' : 'Follow the green ball';
  const left = hello ? hello.repetitions - c.reps_done : Infinity;
  let text: string;
  if (c.score >= 85) text = left === 1 ? 'Great tracking — last one!' : 'Great tracking!';
  else if (c.score >= 70) text = 'Nice and steady';
  else if (c.score >= 50) text = follow;
  else text = `Take your time — ${follow.charAt(0).toLowerCase()}${follow.slice(1)}`;
  // Hold a line for 2.5 s so it can be read.
  if (text !== encourageText && now >= encourageUntil) {
    encourageText = text;
    encourageUntil = now + 2500;
  }
  return encourageText;
}

function statusText(): string {
  if (status.status === 'estopped' || status.mode === 'safe' || status.fault) return 'Stopped for safety';
  if (status.ended || ['completed', 'failed', 'interrupted'].includes(status.status)) return 'Session ended';
  if (status.status === 'paused' || status.paused) return 'Paused';
  if (status.status === 'stopping') return 'Finishing…';
  if (status.status === 'starting') return 'Get ready…';
  if (!status.connected) return 'Reconnecting…';
  return '';
}

function showStatus(): void {
  const text = statusText();
  setText(el.status, text);
  if (el.status) {
    el.status.hidden = !text;
    el.status.dataset.kind =
      text === 'Stopped for safety' ? 'safety' : text === 'Session ended' ? 'ended' : text === 'Paused' ? 'paused' : text ? 'info' : '';
  }
  root.dataset.status = status.status;
  if (text && text !== 'Reconnecting…' && text !== 'Get ready…' && text !== 'Finishing…') setText(el.encourage, '');
}

function showCycleText(c: CycleMsg): void {
  const score = Number.isFinite(c.score) ? Math.round(Math.max(0, Math.min(100, c.score))) : null;
  setText(el.score, score === null ? '—' : String(score));
  if (el.score) el.score.dataset.level = score === null ? '' : score >= 80 ? 'high' : score >= 50 ? 'mid' : 'low';
  if (hello) {
    const left = Math.max(0, hello.repetitions - c.reps_done);
    setText(el.repsLeft, left === 0 ? 'All done!' : left === 1 ? '1 repetition left' : `${left} repetitions left`);
  }
  if (!statusText() || statusText() === 'Reconnecting…') setText(el.encourage, encouragement(c, performance.now()));
}

// ---------------------------------------------------------------- socket

function onMessage(msg: LiveMsg): void {
  switch (msg.type) {
    case 'hello':
      hello = msg;
      status.status = msg.status ?? status.status;
      root.dataset.exercise = msg.exercise?.kind ?? '';
      hand.clearTrail();
      drawnKey = '';
      setupPath(msg);
      void setupArm(msg);
      break;
    case 'cycle':
      lastCycle = msg;
      status.mode = msg.mode;
      status.fault = msg.fault;
      status.paused = !!msg.paused;
      drawCycle(msg);
      cyclesPending++;
      document.body.dataset.hand = JSON.stringify(msg.hand);
      showCycleText(msg);
      break;
    case 'state':
      status.status = msg.status;
      if (msg.mode != null) status.mode = msg.mode;
      if (msg.fault !== undefined) status.fault = msg.fault;
      break;
    case 'end':
      status.ended = true;
      status.status = msg.status ?? status.status;
      break;
  }
  showStatus();
}

showStatus();
const wsPath = root.dataset.ws;
if (wsPath) {
  new LiveSocket(wsUrl(wsPath), {
    onMessage,
    onConnection(connected) {
      status.connected = connected;
      showStatus();
    },
  });
}
