// plate.js — the plate on a canvas: every pit of the plan, the drilled ones
// filled, and the tool.
//
// Pits are drilled in the plan's order and a job's pits_done counts them
// from its start, so "drilled" is a prefix of the pit list: an update draws
// only the pits drilled since the last one, on top of what is there, and a
// 100,000-pit plate costs per frame only its new pits. The whole plate is
// redrawn only for a new plan or a count that went down (a job restarted).
// The tool is on a second canvas above, cleared and redrawn alone. A pit
// shallower than the plan's min_depth gets no plunge: it is drawn faint and
// never filled, so the filled pits are exactly the plunges the machine made.
// Plan coordinates are millimetres with y up; the canvas's y runs down.

import { onceAFrame } from './format.js';

const UNDRILLED = '#3a4150';
const DRILLED = '#f2c14e';
const PLATE = '#262c38';
const NOT_CUT = '#2c3340';

export class Plate {
  constructor(canvas, toolCanvas = null) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.tool = toolCanvas?.getContext('2d') ?? null;
    this.plan = null;
    this.drawn = 0;      // pits drawn as drilled
    this.wanted = 0;     // pits the daemon says are drilled
    this.schedule = onceAFrame(() => this.frame());
  }

  // plan: {width, height, diameter, pits: [x, y, depth, ...]} (mm)
  setPlan(plan) {
    this.plan = plan;
    const w = this.canvas.width, h = this.canvas.height;
    this.scale = Math.min(w / plan.width, h / plan.height);
    this.ox = (w - plan.width * this.scale) / 2;
    this.oy = (h - plan.height * this.scale) / 2;
    this.radius = Math.max(0.5, (plan.diameter / 2) * this.scale);
    this.count = plan.pits.length / 3;
    this.redraw();
  }

  clear() {
    this.plan = null;
    this.count = this.drawn = this.wanted = 0;
    this.ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    this.tool?.clearRect(0, 0, this.canvas.width, this.canvas.height);
  }

  // pits_done from a progress or job event; drawn at the next frame.
  setDone(n) {
    this.wanted = Math.max(0, Math.min(n, this.count || 0));
    this.schedule();
  }

  setTool(x, y) {
    this.toolAt = x == null ? null : [x, y];
    this.schedule();
  }

  frame() {
    if (!this.plan) return;
    if (this.wanted < this.drawn) this.redraw();
    if (this.wanted > this.drawn) {
      this.pits(this.drawn, this.wanted, DRILLED);
      this.drawn = this.wanted;
    }
    this.drawTool();
  }

  redraw() {
    const c = this.ctx, p = this.plan;
    c.clearRect(0, 0, this.canvas.width, this.canvas.height);
    c.fillStyle = PLATE;
    c.fillRect(this.ox, this.oy, p.width * this.scale, p.height * this.scale);
    this.pits(0, this.count, UNDRILLED);
    this.pits(0, this.count, NOT_CUT, false);
    this.drawn = 0;
    if (this.wanted) {
      this.pits(0, this.wanted, DRILLED);
      this.drawn = this.wanted;
    }
  }

  // Pits [from, to) that are cut (or, cut false, those that are not) in one
  // path and one fill: tiny ones as squares, which cost a fraction of an arc
  // and look the same below two pixels.
  pits(from, to, color, cut = true) {
    const c = this.ctx, a = this.plan.pits, s = this.scale, r = this.radius, ox = this.ox;
    const oy = this.oy + this.plan.height * s, min = this.plan.min_depth ?? 0;
    c.fillStyle = color;
    if (r < 1.5) {
      const d = Math.max(1, 2 * r);
      for (let i = from; i < to; i++)
        if ((a[3 * i + 2] >= min) === cut) c.fillRect(ox + a[3 * i] * s - r, oy - a[3 * i + 1] * s - r, d, d);
      return;
    }
    c.beginPath();
    for (let i = from; i < to; i++) {
      if ((a[3 * i + 2] >= min) !== cut) continue;
      const x = ox + a[3 * i] * s, y = oy - a[3 * i + 1] * s;
      c.moveTo(x + r, y);
      c.arc(x, y, r, 0, 2 * Math.PI);
    }
    c.fill();
  }

  drawTool() {
    const t = this.tool;
    if (!t) return;
    t.clearRect(0, 0, t.canvas.width, t.canvas.height);
    if (!this.toolAt || !this.plan) return;
    const x = this.ox + this.toolAt[0] * this.scale, y = this.oy + (this.plan.height - this.toolAt[1]) * this.scale;
    t.strokeStyle = '#ff5d5d';
    t.lineWidth = 2;
    t.beginPath();
    t.arc(x, y, Math.max(6, this.radius * 1.6), 0, 2 * Math.PI);
    t.moveTo(x - 12, y);
    t.lineTo(x + 12, y);
    t.moveTo(x, y - 12);
    t.lineTo(x, y + 12);
    t.stroke();
  }
}
