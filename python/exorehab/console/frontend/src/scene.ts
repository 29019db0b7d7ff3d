// The three.js scene shared by the live page and the patient view: a stick
// model of the exoskeleton's arm drawn from its URDF (the models have no
// visual geometry: only links, joint origins, axes and limits), a translucent
// ghost posed at the reference, the exercise path, the target and the hand.
//
// All positions are metres in the URDF root frame (`world`, z up), which is
// also the scene's frame. The scene renders only when something changed.

import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import URDFLoader from 'urdf-loader';
import type { URDFJoint, URDFRobot } from 'urdf-loader';
import type { Vec3 } from './socket';

const Y_AXIS = new THREE.Vector3(0, 1, 0);

export interface StickStyle {
  link: number;
  joint: number;
  hand: number;
  opacity: number;
  radius: number;
}

export const SOLID_ARM: StickStyle = { link: 0xd8dde6, joint: 0x3d8bfd, hand: 0x3d8bfd, opacity: 1, radius: 0.02 };
export const GHOST_ARM: StickStyle = { link: 0x39d98a, joint: 0x39d98a, hand: 0x39d98a, opacity: 0.28, radius: 0.022 };

/** Parses a URDF into urdf-loader's robot (no meshes to load: the models have none). */
export function parseUrdf(text: string): URDFRobot {
  const loader = new URDFLoader();
  loader.parseVisual = false;
  loader.parseCollision = false;
  const robot = loader.parse(text);
  // Show the measured posture as it is, even past a limit (a JointLimit fault).
  for (const joint of Object.values(robot.joints)) joint.ignoreLimits = true;
  robot.updateMatrixWorld(true);
  return robot;
}

interface Segment {
  from: THREE.Object3D;
  to: THREE.Object3D;
  mesh: THREE.Mesh;
}

/**
 * A stick model of a URDF: for each joint a cylinder from its parent's joint
 * origin to its own origin, a sphere at every moving joint and a larger one at
 * the end effector (the deepest link).
 */
export class StickArm {
  readonly group = new THREE.Group();
  readonly robot: URDFRobot;
  /** The end effector: the deepest link of the tree. */
  readonly tip: THREE.Object3D;
  /** The first moving joint (the shoulder). */
  readonly shoulder: THREE.Object3D;
  /** Sum of the segments' lengths (the arm's reach). */
  readonly reach: number;
  private readonly segments: Segment[] = [];
  private readonly joints: { obj: THREE.Object3D; mesh: THREE.Mesh }[] = [];
  private readonly tipMesh: THREE.Mesh;
  private readonly tmpA = new THREE.Vector3();
  private readonly tmpB = new THREE.Vector3();

  constructor(urdfText: string, style: StickStyle) {
    this.robot = parseUrdf(urdfText);
    const translucent = style.opacity < 1;
    const mat = (color: number) =>
      new THREE.MeshStandardMaterial({
        color,
        roughness: 0.55,
        metalness: 0.05,
        transparent: translucent,
        opacity: style.opacity,
        depthWrite: !translucent,
      });
    const linkMat = mat(style.link);
    const jointMat = mat(style.joint);
    const handMat = mat(style.hand);
    const cyl = new THREE.CylinderGeometry(style.radius, style.radius, 1, 20, 1);
    const ball = new THREE.SphereGeometry(style.radius * 1.5, 24, 16);
    const bigBall = new THREE.SphereGeometry(style.radius * 2.4, 32, 20);

    // Depth of each link below the root, to find the deepest one.
    let tip: THREE.Object3D = this.robot;
    let tipDepth = -1;
    let reach = 0;
    let shoulder: THREE.Object3D | null = null;
    const visit = (obj: THREE.Object3D, depth: number, lastFrame: THREE.Object3D) => {
      for (const child of obj.children) {
        const joint = child as unknown as URDFJoint;
        if (joint.isURDFJoint) {
          const from = lastFrame;
          const a = from.getWorldPosition(new THREE.Vector3());
          const b = joint.getWorldPosition(new THREE.Vector3());
          const length = a.distanceTo(b);
          if (length > 1e-4) {
            const mesh = new THREE.Mesh(cyl, linkMat);
            this.segments.push({ from, to: joint, mesh });
            this.group.add(mesh);
            reach += length;
          }
          if (joint.jointType !== 'fixed') {
            shoulder ??= joint;
            const mesh = new THREE.Mesh(ball, jointMat);
            this.joints.push({ obj: joint, mesh });
            this.group.add(mesh);
          }
          visit(joint, depth + 1, joint);
        } else if ((child as { isURDFLink?: boolean }).isURDFLink) {
          if (depth > tipDepth) {
            tipDepth = depth;
            tip = child;
          }
          visit(child, depth, lastFrame);
        }
      }
    };
    visit(this.robot, 0, this.robot);
    this.tip = tip;
    this.shoulder = shoulder ?? this.robot;
    this.reach = Math.max(reach, 0.2);
    this.tipMesh = new THREE.Mesh(bigBall, handMat);
    this.group.add(this.tipMesh);
    if (translucent) this.group.renderOrder = 1;
    this.update();
  }

  /** Sets the named joints' values (rad or m) and moves the sticks. */
  setPose(names: string[], q: number[]): void {
    const n = Math.min(names.length, q.length);
    for (let i = 0; i < n; i++) {
      const v = q[i];
      if (Number.isFinite(v)) this.robot.setJointValue(names[i], v);
    }
    this.update();
  }

  /** The end effector's position in the root frame. */
  tipPosition(out = new THREE.Vector3()): THREE.Vector3 {
    return this.tip.getWorldPosition(out);
  }

  private update(): void {
    this.robot.updateMatrixWorld(true);
    const a = this.tmpA;
    const b = this.tmpB;
    for (const s of this.segments) {
      s.from.getWorldPosition(a);
      s.to.getWorldPosition(b);
      const length = a.distanceTo(b);
      s.mesh.position.copy(a).add(b).multiplyScalar(0.5);
      b.sub(a).normalize();
      s.mesh.quaternion.setFromUnitVectors(Y_AXIS, b);
      s.mesh.scale.set(1, length, 1);
    }
    for (const j of this.joints) j.obj.getWorldPosition(j.mesh.position);
    this.tip.getWorldPosition(this.tipMesh.position);
  }

  dispose(): void {
    this.group.traverse((o) => {
      const m = o as THREE.Mesh;
      if (m.isMesh) {
        m.geometry.dispose();
        (m.material as THREE.Material).dispose();
      }
    });
    this.group.removeFromParent();
  }
}

/** A sphere that leaves a short fading trail of its last positions. */
export class TrailedBall {
  readonly group = new THREE.Group();
  readonly ball: THREE.Mesh;
  private readonly trail: THREE.InstancedMesh | null = null;
  private readonly history: THREE.Vector3[] = [];
  private readonly dummy = new THREE.Object3D();
  private readonly count: number;
  private readonly radius: number;

  /** `radius` 0 draws the trail alone (the ball is hidden). */
  constructor(color: number, radius: number, background: number, count = 28) {
    this.count = count;
    this.radius = radius;
    const mat = new THREE.MeshStandardMaterial({
      color,
      emissive: color,
      emissiveIntensity: 0.55,
      roughness: 0.35,
    });
    const trailRadius = radius > 0 ? radius * 0.6 : 0.012;
    this.ball = new THREE.Mesh(new THREE.SphereGeometry(Math.max(radius, 1e-3), 32, 20), mat);
    this.ball.visible = radius > 0;
    this.group.add(this.ball);
    this.group.visible = false;
    if (count <= 0) return;
    const trail = new THREE.InstancedMesh(
      new THREE.SphereGeometry(trailRadius, 12, 8),
      new THREE.MeshBasicMaterial({ color: 0xffffff }),
      count,
    );
    const c = new THREE.Color();
    const from = new THREE.Color(color);
    // Fade towards the background, but not into it: the trail stays visible over the path.
    const to = from.clone().lerp(new THREE.Color(background), 0.75);
    for (let i = 0; i < count; i++) {
      c.copy(from).lerp(to, i / Math.max(1, count - 1));
      trail.setColorAt(i, c);
    }
    trail.count = 0;
    trail.frustumCulled = false;
    this.trail = trail;
    this.group.add(trail);
  }

  set(p: Vec3 | THREE.Vector3 | null): void {
    if (!p) {
      this.group.visible = false;
      return;
    }
    const v = Array.isArray(p) ? new THREE.Vector3(p[0], p[1], p[2]) : p.clone();
    this.group.visible = true;
    this.ball.position.copy(v);
    const trail = this.trail;
    if (!trail) return;
    const last = this.history[0];
    // One trail point per ~4 mm of motion, so the trail has a length when moving.
    if (!last || last.distanceToSquared(v) > 0.004 * 0.004) {
      this.history.unshift(v);
      if (this.history.length > this.count) this.history.pop();
    }
    const n = this.history.length;
    for (let i = 0; i < n; i++) {
      this.dummy.position.copy(this.history[i]);
      const s = 1 - i / this.count;
      this.dummy.scale.setScalar(Math.max(0.3, s));
      this.dummy.updateMatrix();
      trail.setMatrixAt(i, this.dummy.matrix);
    }
    trail.count = n;
    trail.instanceMatrix.needsUpdate = true;
  }

  clearTrail(): void {
    this.history.length = 0;
    if (this.trail) this.trail.count = 0;
  }

  get sphereRadius(): number {
    return this.radius;
  }
}

export interface SceneOptions {
  background: number;
  orbit: boolean;
  grid: boolean;
  /** Called after each rendered frame with the number of frames rendered. */
  onRender?: (frames: number) => void;
}

/**
 * Renderer, camera, lights, a floor grid and an on-demand render loop: a
 * requestAnimationFrame loop that draws only when `invalidate()` was called
 * since the last frame.
 */
export class ExoScene {
  readonly scene = new THREE.Scene();
  readonly camera: THREE.PerspectiveCamera;
  readonly renderer: THREE.WebGLRenderer;
  readonly controls: OrbitControls | null = null;
  private grid: THREE.GridHelper | null = null;
  private dirty = true;
  private frames = 0;
  private readonly opts: SceneOptions;

  constructor(
    readonly canvas: HTMLCanvasElement,
    opts: SceneOptions,
  ) {
    this.opts = opts;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, powerPreference: 'low-power' });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.scene.background = new THREE.Color(opts.background);
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.01, 50);
    this.camera.up.set(0, 0, 1);
    this.camera.position.set(1.6, -1.6, 0.8);
    this.camera.lookAt(0, 0, 0);

    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x445066, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.8);
    sun.position.set(1.5, -2, 3);
    this.scene.add(sun);

    if (opts.grid) this.setFloor(-1.0);
    if (opts.orbit) {
      const controls = new OrbitControls(this.camera, canvas);
      controls.enableDamping = false;
      controls.addEventListener('change', () => this.invalidate());
      this.controls = controls;
    }

    const resize = () => {
      const w = Math.max(1, canvas.clientWidth);
      const h = Math.max(1, canvas.clientHeight);
      this.renderer.setSize(w, h, false);
      this.camera.aspect = w / h;
      this.camera.updateProjectionMatrix();
      this.invalidate();
    };
    resize();
    new ResizeObserver(resize).observe(canvas);
    requestAnimationFrame(this.loop);
  }

  /** A 2 m floor grid (10 cm cells) in the plane z = `z`. */
  setFloor(z: number): void {
    if (!this.opts.grid) return;
    if (this.grid) this.grid.removeFromParent();
    const grid = new THREE.GridHelper(2.4, 24, 0x6b7487, 0x3a4150);
    grid.rotation.x = Math.PI / 2; // GridHelper lies in x-z; the scene is z-up.
    grid.position.z = z;
    this.scene.add(grid);
    this.grid = grid;
    this.invalidate();
  }

  /** Looks at `target` from direction `dir` (need not be unit), far enough to see a sphere of `radius`. */
  frame(target: THREE.Vector3, radius: number, dir: THREE.Vector3): void {
    const fov = THREE.MathUtils.degToRad(this.camera.fov);
    const fit = Math.min(fov, 2 * Math.atan(Math.tan(fov / 2) * this.camera.aspect));
    const dist = (radius * 1.15) / Math.sin(fit / 2);
    this.camera.position.copy(target).addScaledVector(dir.clone().normalize(), dist);
    this.camera.near = Math.max(0.01, dist / 100);
    this.camera.far = dist * 20;
    this.camera.updateProjectionMatrix();
    this.camera.lookAt(target);
    if (this.controls) {
      this.controls.target.copy(target);
      this.controls.update();
    }
    this.invalidate();
  }

  invalidate(): void {
    this.dirty = true;
  }

  get framesRendered(): number {
    return this.frames;
  }

  private loop = (): void => {
    requestAnimationFrame(this.loop);
    if (!this.dirty) return;
    this.dirty = false;
    this.renderer.render(this.scene, this.camera);
    this.frames++;
    this.opts.onRender?.(this.frames);
  };
}

/** A tube along a polyline (the exercise's path). */
export function pathTube(points: Vec3[], radius: number, color: number, opacity = 1): THREE.Mesh | null {
  const pts = points.filter((p) => p && p.length >= 3 && p.every(Number.isFinite)).map((p) => new THREE.Vector3(p[0], p[1], p[2]));
  if (pts.length < 2) return null;
  const first = pts[0];
  const last = pts[pts.length - 1];
  const closed = pts.length > 3 && first.distanceTo(last) < 1e-3;
  if (closed) pts.pop();
  const curve = new THREE.CatmullRomCurve3(pts, closed, 'centripetal');
  const segments = Math.min(1024, Math.max(64, pts.length * 4));
  const geometry = new THREE.TubeGeometry(curve, segments, radius, 14, closed);
  const material = new THREE.MeshStandardMaterial({
    color,
    emissive: color,
    emissiveIntensity: 0.25,
    roughness: 0.6,
    transparent: opacity < 1,
    opacity,
    depthWrite: opacity >= 1,
  });
  return new THREE.Mesh(geometry, material);
}

/** Centre and radius of the smallest axis-aligned box's bounding sphere around points. */
export function boundsOf(points: THREE.Vector3[]): { center: THREE.Vector3; radius: number } {
  const box = new THREE.Box3().setFromPoints(points);
  const sphere = box.getBoundingSphere(new THREE.Sphere());
  return { center: sphere.center, radius: Math.max(sphere.radius, 0.05) };
}

/** Fetches a same-origin URDF with the session's cookies. */
export async function fetchUrdf(url: string): Promise<string> {
  const res = await fetch(url, { credentials: 'same-origin' });
  if (!res.ok) throw new Error(`URDF ${url}: HTTP ${res.status}`);
  return res.text();
}

/**
 * The normal of the plane that best fits the points (the covariance's
 * eigenvector of least eigenvalue, by Jacobi rotations), or null when the
 * points are nearly on a line or a point (no plane to face).
 */
export function planeNormal(points: THREE.Vector3[]): THREE.Vector3 | null {
  const n = points.length;
  if (n < 3) return null;
  const c = new THREE.Vector3();
  for (const p of points) c.add(p);
  c.divideScalar(n);
  const a = [
    [0, 0, 0],
    [0, 0, 0],
    [0, 0, 0],
  ];
  for (const p of points) {
    const d = [p.x - c.x, p.y - c.y, p.z - c.z];
    for (let i = 0; i < 3; i++) for (let j = 0; j < 3; j++) a[i][j] += (d[i] * d[j]) / n;
  }
  const v = [
    [1, 0, 0],
    [0, 1, 0],
    [0, 0, 1],
  ];
  for (let sweep = 0; sweep < 32; sweep++) {
    const off = a[0][1] ** 2 + a[0][2] ** 2 + a[1][2] ** 2;
    if (off < 1e-30) break;
    for (const [p, q] of [
      [0, 1],
      [0, 2],
      [1, 2],
    ]) {
      if (Math.abs(a[p][q]) < 1e-300) continue;
      const theta = (a[q][q] - a[p][p]) / (2 * a[p][q]);
      const t = Math.sign(theta || 1) / (Math.abs(theta) + Math.sqrt(theta * theta + 1));
      const cs = 1 / Math.sqrt(t * t + 1);
      const sn = t * cs;
      for (let k = 0; k < 3; k++) {
        const akp = a[k][p];
        const akq = a[k][q];
        a[k][p] = cs * akp - sn * akq;
        a[k][q] = sn * akp + cs * akq;
      }
      for (let k = 0; k < 3; k++) {
        const apk = a[p][k];
        const aqk = a[q][k];
        a[p][k] = cs * apk - sn * aqk;
        a[q][k] = sn * apk + cs * aqk;
      }
      for (let k = 0; k < 3; k++) {
        const vkp = v[k][p];
        const vkq = v[k][q];
        v[k][p] = cs * vkp - sn * vkq;
        v[k][q] = sn * vkp + cs * vkq;
      }
    }
  }
  const ev = [a[0][0], a[1][1], a[2][2]];
  const order = [0, 1, 2].sort((i, j) => ev[i] - ev[j]);
  const [lo, mid] = order;
  // Nearly a line: the second-largest spread is tiny next to the largest.
  if (ev[mid] < 1e-3 * ev[order[2]] || ev[order[2]] <= 0) return null;
  return new THREE.Vector3(v[0][lo], v[1][lo], v[2][lo]).normalize();
}
