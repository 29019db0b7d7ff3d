// The therapist's live session page: E-STOP and session buttons, the
// supervisor's state, a 3D stick model of the arm (measured and reference
// postures) and live plots, fed by the session's WebSocket.
//
// The E-STOP handlers are installed first, before anything that could fail
// (WebGL, the URDF, the socket), and the E-STOP button is never disabled.

import 'uplot/dist/uPlot.min.css';
import * as THREE from 'three';
import { ExoScene, GHOST_ARM, SOLID_ARM, StickArm, TrailedBall, fetchUrdf, pathTube } from './scene';
import { ForcePlot, JointPlot } from './plots';
import { LiveSocket, wsUrl } from './socket';
import type { CycleMsg, HelloMsg, LiveMsg } from './socket';

declare global {
  interface Window {
    exorehabEstopPressedAt?: number;
    exorehabSafeSeenAt?: number;
  }
}

const root = document.getElementById('live') as HTMLElement;
const cfg = {
  ws: root.dataset.ws ?? '',
  api: (root.dataset.api ?? '').replace(/\/+$/, ''),
  csrf: root.dataset.csrf ?? '',
  robot: root.dataset.robot ?? '',
  // The session's e-stop capability: from the page when it was rendered live, else from the socket's hello.
  estopKey: root.dataset.estopKey ?? '',
};

const $ = <T extends HTMLElement = HTMLElement>(id: string) => document.getElementById(id) as T | null;
const el = {
  message: $('message'),
  status: $('session-status'),
  mode: $('sup-mode'),
  fault: $('sup-fault'),
  time: $('session-time'),
  reps: $('reps'),
  error: $('error-deg'),
  force: $('force-n'),
  estop: $<HTMLButtonElement>('btn-estop'),
  pause: $<HTMLButtonElement>('btn-pause'),
  resume: $<HTMLButtonElement>('btn-resume'),
  stop: $<HTMLButtonElement>('btn-stop'),
  reset: $<HTMLButtonElement>('btn-reset'),
  report: $<HTMLAnchorElement>('report-link'),
  select: $<HTMLSelectElement>('plot-joint'),
  plotJoints: $('plot-joints'),
  plotForce: $('plot-force'),
  canvas: $<HTMLCanvasElement>('arm3d'),
};

function setText(node: HTMLElement | null, text: string): void {
  if (node && node.textContent !== text) node.textContent = text;
}

// ---------------------------------------------------------------- messages

/** What #message shows, by source: a command's error wins over the connection's and the server's notes. */
const notes = { command: '', connection: '', server: '' };
function showMessage(): void {
  const text = notes.command || notes.connection || notes.server;
  setText(el.message, text);
  if (el.message) el.message.dataset.kind = notes.command ? 'error' : notes.connection ? 'connection' : text ? 'info' : '';
}

// ---------------------------------------------------------------- commands

async function post(action: string): Promise<boolean> {
  try {
    const headers: Record<string, string> = { 'Content-Type': 'application/json', 'X-CSRF-Token': cfg.csrf };
    // An e-stop carries the session's key: it works whatever became of the sign-in.
    if (action === 'estop' && cfg.estopKey) headers['X-Estop-Key'] = cfg.estopKey;
    const res = await fetch(`${cfg.api}/${action}`, {
      method: 'POST',
      credentials: 'same-origin',
      headers,
      body: '{}',
      keepalive: true,
    });
    if (res.ok) {
      notes.command = '';
      showMessage();
      return true;
    }
    let detail = `${res.status} ${res.statusText}`.trim();
    try {
      const body = (await res.json()) as { detail?: unknown };
      detail = formatDetail(body.detail) || detail;
    } catch {
      /* not JSON: keep the HTTP status */
    }
    notes.command = `${label(action)} refused: ${detail}`;
  } catch (err) {
    notes.command = `${label(action)} not sent: ${(err as Error).message || 'network error'}`;
  }
  showMessage();
  return false;
}

function label(action: string): string {
  return action === 'estop' ? 'E-STOP' : action.charAt(0).toUpperCase() + action.slice(1);
}

/** FastAPI's `detail`: a string, or a list of validation errors with `msg`. */
function formatDetail(detail: unknown): string {
  if (typeof detail === 'string') return detail;
  if (Array.isArray(detail)) {
    return detail.map((d) => (d && typeof d === 'object' && 'msg' in d ? String((d as { msg: unknown }).msg) : JSON.stringify(d))).join('; ');
  }
  return detail == null ? '' : JSON.stringify(detail);
}

// ---------------------------------------------------------------- E-STOP

let lastEstop = -Infinity;
let awaitingSafe = false;

function estop(): void {
  const now = performance.now();
  if (now - lastEstop < 250) return; // one press = pointerdown + click (+ key repeat)
  lastEstop = now;
  if (!awaitingSafe) {
    window.exorehabEstopPressedAt = now;
    window.exorehabSafeSeenAt = undefined;
    delete document.body.dataset.safe;
    awaitingSafe = true;
  }
  void post('estop');
}

function sawMode(mode: string | null | undefined): void {
  if (awaitingSafe && mode === 'safe') {
    window.exorehabSafeSeenAt = performance.now();
    document.body.dataset.safe = '1';
    awaitingSafe = false;
  }
}

function isTextField(target: EventTarget | null): boolean {
  const t = target as HTMLElement | null;
  if (!t || !t.tagName) return false;
  if (t.isContentEditable || t.tagName === 'TEXTAREA') return true;
  if (t.tagName !== 'INPUT') return false;
  const type = (t as HTMLInputElement).type;
  return !['button', 'checkbox', 'radio', 'range', 'submit', 'reset', 'color', 'file', 'image'].includes(type);
}

if (el.estop) {
  el.estop.disabled = false;
  el.estop.addEventListener('pointerdown', (e) => {
    e.preventDefault();
    estop();
  });
  el.estop.addEventListener('click', () => estop());
}
// Escape anywhere; Space anywhere except while typing in a text field.
document.addEventListener(
  'keydown',
  (e) => {
    const space = e.code === 'Space' || e.key === ' ';
    if (e.key === 'Escape' || (space && !isTextField(e.target))) {
      e.preventDefault(); // no button activation, no scrolling, no select opening
      e.stopPropagation();
      estop();
    }
  },
  { capture: true },
);
document.addEventListener(
  'keyup',
  (e) => {
    if ((e.code === 'Space' || e.key === ' ') && !isTextField(e.target)) e.preventDefault();
  },
  { capture: true },
);

for (const [btn, action] of [
  [el.pause, 'pause'],
  [el.resume, 'resume'],
  [el.stop, 'stop'],
  [el.reset, 'reset'],
] as const) {
  btn?.addEventListener('click', () => {
    if (!btn.disabled) void post(action);
  });
}

// ---------------------------------------------------------------- state

const ENDED = new Set(['completed', 'failed', 'interrupted']);
const state = {
  status: '',
  mode: '',
  fault: null as string | null,
  paused: false,
  ended: false,
};

function updateControls(): void {
  const ended = state.ended || ENDED.has(state.status);
  const latched = !ended && (state.mode === 'safe' || state.fault != null || state.status === 'estopped');
  const running = !ended && !latched && state.status === 'running';
  const paused = !ended && !latched && state.status === 'paused';
  if (el.pause) el.pause.disabled = !running;
  if (el.resume) el.resume.disabled = !paused;
  // After an e-stop or a fault the arm is held: Stop ends the session there (the server quits the loop).
  if (el.stop) el.stop.disabled = !(running || paused || latched);
  if (el.reset) el.reset.disabled = !latched;
  if (el.estop) el.estop.disabled = false;

  setText(el.status, state.status || '…');
  if (el.status) el.status.dataset.status = state.status;
  const shown = state.paused && state.mode !== 'safe' ? 'paused' : state.mode;
  setText(el.mode, MODE_TEXT[shown] ?? shown ?? '—');
  if (el.mode) el.mode.dataset.mode = shown || '';
  setText(el.fault, state.fault ?? '—');
  if (el.fault) el.fault.dataset.fault = state.fault ? '1' : '';
  document.body.dataset.status = state.status;
}

const MODE_TEXT: Record<string, string> = {
  ramp_in: 'ramp in',
  running: 'running',
  ramp_out: 'ramp out',
  stopped: 'stopped',
  safe: 'SAFE',
  paused: 'paused',
};

function clock(s: number): string {
  if (!Number.isFinite(s) || s < 0) return '—';
  const m = Math.floor(s / 60);
  const r = s - m * 60;
  return `${m}:${r < 10 ? '0' : ''}${r.toFixed(1)}`;
}

// ---------------------------------------------------------------- 3D view

let view: ExoScene | null = null;
try {
  if (el.canvas) {
    view = new ExoScene(el.canvas, {
      background: 0x161b26,
      orbit: true,
      grid: true,
      onRender: (n) => {
        document.body.dataset.armFrames = String(n);
      },
    });
  }
} catch (err) {
  notes.server = `3D view unavailable: ${(err as Error).message}`;
  showMessage();
}

let hello: HelloMsg | null = null;
let arm: StickArm | null = null;
let ghost: StickArm | null = null;
let urdfFor = '';
let path: THREE.Mesh | null = null;
const target = new TrailedBall(0x22dd55, 0.022, 0x161b26, 0);
// The arm's tip is the hand; its trail shows where the hand has been.
const hand = new TrailedBall(0xffc400, 0, 0x161b26, 24);
view?.scene.add(target.group, hand.group);
let lastCycle: CycleMsg | null = null;

async function setupArm(h: HelloMsg): Promise<void> {
  if (!view || !h.urdf_url || urdfFor === h.urdf_url) return;
  urdfFor = h.urdf_url;
  try {
    const text = await fetchUrdf(h.urdf_url);
    arm?.dispose();
    ghost?.dispose();
    arm = new StickArm(text, SOLID_ARM);
    ghost = new StickArm(text, GHOST_ARM);
    view.scene.add(ghost.group, arm.group);
    const shoulder = arm.shoulder.getWorldPosition(new THREE.Vector3());
    view.setFloor(shoulder.z - arm.reach - 0.05);
    // From the patient's right side, a little in front and above, looking at the
    // shoulder (the models' x points forward from the patient, y to the left).
    view.frame(shoulder, 0.85 * arm.reach, new THREE.Vector3(0.45, -1.0, 0.35));
    if (lastCycle) poseArm(lastCycle, true);
  } catch (err) {
    urdfFor = '';
    notes.server = `3D view unavailable: ${(err as Error).message}`;
    showMessage();
  }
}

function setupPath(h: HelloMsg): void {
  if (!view) return;
  if (path) {
    path.removeFromParent();
    path.geometry.dispose();
    (path.material as THREE.Material).dispose();
    path = null;
  }
  if (h.path && h.path.length > 1) {
    path = pathTube(h.path, 0.006, 0x8fb8ff, 0.7);
    if (path) view.scene.add(path);
  }
  view.invalidate();
}

let posedKey = '';

function poseArm(c: CycleMsg, force = false): void {
  if (!view) return;
  // Nothing moved (paused, stopped): nothing to draw.
  const key = JSON.stringify([c.q, c.q_des, c.hand, c.hand_des]);
  if (key === posedKey && !force) return;
  posedKey = key;
  const names = hello?.joint_names ?? [];
  if (arm && c.q) arm.setPose(names, c.q);
  if (ghost && c.q_des) ghost.setPose(names, c.q_des);
  target.set(c.hand_des);
  hand.set(c.hand);
  view.invalidate();
}

// ---------------------------------------------------------------- plots

let jointPlot: JointPlot | null = null;
let forcePlot: ForcePlot | null = null;
try {
  if (el.plotJoints) jointPlot = new JointPlot(el.plotJoints);
} catch (err) {
  console.error(err);
}
let hasSensor: boolean | null = null;

function setSensor(present: boolean): void {
  if (hasSensor === present || !el.plotForce) return;
  hasSensor = present;
  el.plotForce.dataset.sensor = present ? 'yes' : 'none';
  el.plotForce.hidden = false;
  if (present && !forcePlot) forcePlot = new ForcePlot(el.plotForce);
  if (!present) setText(el.force, 'no F/T sensor');
}

function fillJointSelect(names: string[], preferred?: string | null): void {
  const sel = el.select;
  if (!sel) return;
  const current = Array.from(sel.options).map((o) => o.value);
  if (current.length === names.length && current.every((v, i) => v === names[i])) return;
  // The exercise's own joint first (the one that moves), else what was chosen before.
  const keep = sel.value || preferred || '';
  sel.replaceChildren(
    ...names.map((n, i) => {
      const o = document.createElement('option');
      o.value = n;
      o.textContent = `${i + 1}. ${n.replace(/_/g, ' ')}`;
      return o;
    }),
  );
  const idx = Math.max(0, names.indexOf(keep));
  sel.selectedIndex = idx;
  jointPlot?.setJointCount(names.length);
  jointPlot?.selectJoint(idx);
}
el.select?.addEventListener('change', () => jointPlot?.selectJoint(Math.max(0, el.select!.selectedIndex)));

function plotLoop(now: number): void {
  requestAnimationFrame(plotLoop);
  jointPlot?.maybeRedraw(now);
  forcePlot?.maybeRedraw(now);
}
requestAnimationFrame(plotLoop);

// ---------------------------------------------------------------- socket

function onMessage(msg: LiveMsg): void {
  switch (msg.type) {
    case 'hello': {
      hello = msg;
      if (msg.estop_key) cfg.estopKey = msg.estop_key;
      state.status = msg.status ?? state.status;
      fillJointSelect(msg.joint_names ?? [], msg.plot_joint);
      setupPath(msg);
      void setupArm(msg);
      root.dataset.exercise = msg.exercise?.kind ?? '';
      break;
    }
    case 'cycle': {
      lastCycle = msg;
      state.mode = msg.mode;
      state.fault = msg.fault;
      state.paused = !!msg.paused;
      sawMode(msg.mode);
      poseArm(msg);
      if (el.canvas && msg.q) el.canvas.dataset.q = JSON.stringify(msg.q);
      if (msg.q && msg.q_des) jointPlot?.push(msg.t, msg.q, msg.q_des);
      if (msg.wrench && msg.wrench.length >= 3) {
        setSensor(true);
        const f = Math.hypot(msg.wrench[0], msg.wrench[1], msg.wrench[2]);
        forcePlot?.push(msg.t, f);
        setText(el.force, `${f.toFixed(1)} N`);
      } else {
        setSensor(false);
      }
      setText(el.time, hello ? `${clock(msg.t)} / ${clock(hello.seconds)}` : clock(msg.t));
      setText(el.reps, hello ? `${msg.reps_done} / ${hello.repetitions}` : String(msg.reps_done));
      setText(el.error, Number.isFinite(msg.error_deg) ? `${msg.error_deg.toFixed(1)}°` : '—');
      break;
    }
    case 'state': {
      state.status = msg.status;
      if (msg.mode !== undefined && msg.mode !== null) state.mode = msg.mode;
      if (msg.fault !== undefined) state.fault = msg.fault;
      if (state.status === 'paused') state.paused = true;
      else if (state.status === 'running') state.paused = false;
      sawMode(msg.mode);
      notes.server = msg.message ?? '';
      showMessage();
      break;
    }
    case 'end': {
      state.ended = true;
      state.status = msg.status ?? state.status;
      if (el.report && msg.report_url) {
        el.report.href = msg.report_url;
        el.report.hidden = false;
      }
      notes.connection = '';
      showMessage();
      break;
    }
  }
  updateControls();
}

updateControls();
if (cfg.ws) {
  new LiveSocket(wsUrl(cfg.ws), {
    onMessage,
    onConnection(connected) {
      notes.connection = connected ? '' : 'reconnecting…';
      showMessage();
    },
  });
} else {
  notes.server = 'No live connection configured for this page.';
  showMessage();
}
