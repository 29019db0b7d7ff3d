// Live plots of the therapist's page (uPlot): the selected joint's measured
// and reference angle (degrees) and the hand's force magnitude |F| (N), over
// the last 10 s. Points are appended at message rate; the charts are redrawn
// at most 20 times a second, and only when new points came.

import uPlot from 'uplot';

export const WINDOW_S = 10;
const REDRAW_MS = 50;
const HEIGHT = 200;

/** A ring of (t, values...) samples kept for the last WINDOW_S seconds. */
class Window {
  t: number[] = [];
  cols: number[][];

  constructor(ncols: number) {
    this.cols = Array.from({ length: ncols }, () => []);
  }

  push(t: number, values: number[]): void {
    const last = this.t.length ? this.t[this.t.length - 1] : -Infinity;
    if (t < last - 1e-9) this.clear(); // time went back: a new session or a restart
    else if (t <= last) return; // a repeated sample
    this.t.push(t);
    for (let i = 0; i < this.cols.length; i++) this.cols[i].push(values[i] ?? NaN);
    // Drop what left the window (in chunks, keeping one point before it).
    let drop = 0;
    const start = t - WINDOW_S;
    while (drop + 1 < this.t.length && this.t[drop + 1] < start) drop++;
    if (drop > 25 || (drop > 0 && this.t.length > 2000)) {
      this.t.splice(0, drop);
      for (const c of this.cols) c.splice(0, drop);
    }
  }

  clear(): void {
    this.t = [];
    for (const c of this.cols) c.length = 0;
  }

  /** Index of the first sample inside the window. */
  firstVisible(): number {
    if (!this.t.length) return 0;
    const start = this.t[this.t.length - 1] - WINDOW_S;
    let i = 0;
    while (i < this.t.length && this.t[i] < start) i++;
    return i;
  }
}

function slidingRange(_u: uPlot, _min: number | null, max: number | null): uPlot.Range.MinMax {
  const hi = max ?? WINDOW_S;
  return [Math.max(0, hi - WINDOW_S), Math.max(WINDOW_S, hi)];
}

function widthOf(el: HTMLElement): number {
  return Math.max(240, Math.floor(el.clientWidth || el.getBoundingClientRect().width || 600));
}

abstract class LivePlot {
  protected chart: uPlot;
  protected dirty = false;
  private lastDraw = 0;
  private width: number;

  constructor(
    protected readonly el: HTMLElement,
    opts: Omit<uPlot.Options, 'width' | 'height'>,
    nseries: number,
  ) {
    this.width = widthOf(el);
    const empty = Array.from({ length: nseries + 1 }, () => [] as number[]) as uPlot.AlignedData;
    this.chart = new uPlot({ ...opts, width: this.width, height: HEIGHT }, empty, el);
    new ResizeObserver(() => {
      const w = widthOf(el);
      if (Math.abs(w - this.width) >= 2) {
        this.width = w;
        this.chart.setSize({ width: w, height: HEIGHT });
      }
    }).observe(el);
  }

  /** Redraws if new points came and the last redraw is at least 50 ms old; returns whether it drew. */
  maybeRedraw(now: number): boolean {
    if (!this.dirty || now - this.lastDraw < REDRAW_MS) return false;
    this.dirty = false;
    this.lastDraw = now;
    this.redraw();
    return true;
  }

  /** Redraws on the next maybeRedraw call, whatever the time since the last one. */
  forceRedraw(): void {
    this.dirty = true;
    this.lastDraw = -Infinity;
  }

  protected abstract redraw(): void;
}

const axisStyle = { stroke: '#3b4252', grid: { stroke: '#e3e6ec', width: 1 }, ticks: { stroke: '#c9ced8', width: 1 } };

export class JointPlot extends LivePlot {
  private data: Window[] = [];
  private joint = 0;
  points = 0;

  constructor(el: HTMLElement) {
    super(
      el,
      {
        class: 'exo-plot',
        legend: { live: false },
        cursor: { drag: { x: false, y: false } },
        scales: { x: { time: false, range: slidingRange }, y: { auto: true } },
        axes: [
          { ...axisStyle, label: 't (s)' },
          { ...axisStyle, label: 'angle (°)', size: 56 },
        ],
        series: [
          {},
          { label: 'q', stroke: '#1f6feb', width: 2, value: (_u, v) => (v == null ? '—' : `${v.toFixed(1)}°`) },
          {
            label: 'q reference',
            stroke: '#1a9d58',
            width: 2,
            dash: [6, 4],
            value: (_u, v) => (v == null ? '—' : `${v.toFixed(1)}°`),
          },
        ],
      },
      2,
    );
  }

  setJointCount(n: number): void {
    if (this.data.length === n) return;
    this.data = Array.from({ length: n }, () => new Window(2));
    this.joint = Math.min(this.joint, Math.max(0, n - 1));
    this.forceRedraw();
  }

  selectJoint(i: number): void {
    this.joint = i;
    this.forceRedraw();
  }

  push(t: number, q: number[], qDes: number[]): void {
    if (this.data.length < q.length) this.setJointCount(q.length);
    const k = 180 / Math.PI;
    for (let j = 0; j < this.data.length; j++) this.data[j].push(t, [q[j] * k, qDes[j] * k]);
    this.dirty = true;
  }

  protected redraw(): void {
    const w = this.data[this.joint];
    if (!w) return;
    const i = w.firstVisible();
    const t = w.t.slice(i);
    this.chart.setData([t, w.cols[0].slice(i), w.cols[1].slice(i)]);
    this.points = t.length;
    document.body.dataset.plotPoints = String(this.points);
  }
}

export class ForcePlot extends LivePlot {
  private data = new Window(1);

  constructor(el: HTMLElement) {
    super(
      el,
      {
        class: 'exo-plot',
        legend: { live: false },
        cursor: { drag: { x: false, y: false } },
        scales: { x: { time: false, range: slidingRange }, y: { auto: true, range: (_u, _lo, hi) => [0, Math.max(5, (hi ?? 0) * 1.1)] } },
        axes: [
          { ...axisStyle, label: 't (s)' },
          { ...axisStyle, label: '|F| (N)', size: 56 },
        ],
        series: [{}, { label: '|F|', stroke: '#c2410c', width: 2, fill: 'rgba(194,65,12,0.08)' }],
      },
      1,
    );
  }

  push(t: number, force: number): void {
    this.data.push(t, [force]);
    this.dirty = true;
  }

  protected redraw(): void {
    const i = this.data.firstVisible();
    this.chart.setData([this.data.t.slice(i), this.data.cols[0].slice(i)]);
  }
}
