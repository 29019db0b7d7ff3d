// The live session's WebSocket (server → browser JSON text frames) and its
// message types. Reconnects with backoff (0.5 s doubling to 5 s) on close,
// except after the server's `end` message.

export type Vec3 = [number, number, number];

export interface HelloMsg {
  type: 'hello';
  robot: string;
  urdf_url: string;
  joint_names: string[];
  /** The joint the live plot shows first: the one the exercise moves most. */
  plot_joint?: string | null;
  lower: number[];
  upper: number[];
  exercise: { name: string; kind: 'joint' | 'cartesian' | 'active' | string };
  path: Vec3[] | null;
  repetitions: number;
  seconds: number;
  status: string;
  /** The session's e-stop capability (signed-in viewers only): an e-stop sent with it needs no sign-in. */
  estop_key?: string;
}

export interface CycleMsg {
  type: 'cycle';
  t: number;
  q: number[];
  q_des: number[];
  tau: number[];
  wrench: number[] | null;
  hand: Vec3 | null;
  hand_des: Vec3 | null;
  mode: string;
  fault: string | null;
  paused: boolean;
  reps_done: number;
  score: number;
  error_deg: number;
}

export interface StateMsg {
  type: 'state';
  status: string;
  mode: string | null;
  fault: string | null;
  message: string | null;
}

export interface EndMsg {
  type: 'end';
  status: string;
  report_url: string | null;
}

export type LiveMsg = HelloMsg | CycleMsg | StateMsg | EndMsg;

export interface LiveHandlers {
  onMessage(msg: LiveMsg): void;
  /** Called when the socket opens (true) or closes and a reconnect is scheduled (false). */
  onConnection?(connected: boolean, retryInSeconds: number): void;
}

/** `ws://` or `wss://` URL for a same-origin path such as `/api/sessions/7/live`. */
export function wsUrl(path: string): string {
  const url = new URL(path, window.location.href);
  url.protocol = window.location.protocol === 'https:' ? 'wss:' : 'ws:';
  return url.toString();
}

const BACKOFF_MIN = 0.5;
const BACKOFF_MAX = 5.0;

export class LiveSocket {
  private ws: WebSocket | null = null;
  private backoff = BACKOFF_MIN;
  private ended = false;
  private timer: number | undefined;

  constructor(
    private readonly url: string,
    private readonly handlers: LiveHandlers,
  ) {
    this.connect();
  }

  /** True once the server said `end`: no reconnect after that. */
  get isEnded(): boolean {
    return this.ended;
  }

  private connect(): void {
    this.timer = undefined;
    let ws: WebSocket;
    try {
      ws = new WebSocket(this.url);
    } catch {
      this.scheduleReconnect();
      return;
    }
    this.ws = ws;
    ws.onopen = () => {
      this.backoff = BACKOFF_MIN;
      this.handlers.onConnection?.(true, 0);
    };
    ws.onmessage = (ev: MessageEvent) => {
      if (typeof ev.data !== 'string') return;
      let msg: LiveMsg;
      try {
        msg = JSON.parse(ev.data) as LiveMsg;
      } catch {
        return;
      }
      if (msg.type === 'end') this.ended = true;
      this.handlers.onMessage(msg);
    };
    ws.onclose = () => {
      if (this.ws === ws) this.ws = null;
      if (!this.ended) this.scheduleReconnect();
    };
    // onerror is always followed by onclose.
  }

  private scheduleReconnect(): void {
    if (this.ended || this.timer !== undefined) return;
    const wait = this.backoff;
    this.backoff = Math.min(BACKOFF_MAX, this.backoff * 2);
    this.handlers.onConnection?.(false, wait);
    this.timer = window.setTimeout(() => this.connect(), wait * 1000);
  }
}
