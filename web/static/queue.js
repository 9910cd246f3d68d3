// queue.js — every job the daemon knows, in queue order: state, progress,
// ETA, times, previews of planned and finished ones, and move / approve /
// cancel. Events update one row's data; the table is redrawn at most once
// a frame.

import * as api from './api.js';
import { clock, duration, el, FINISHED, onceAFrame } from './format.js';

const $ = (id) => document.getElementById(id);
const HAS_PREVIEW = new Set(['planned', 'awaiting_approval', 'running', 'held', 'stopped', 'completed']);

export class Queue {
  constructor(notify) {
    this.notify = notify;
    this.jobs = new Map();
    this.order = [];
    this.schedule = onceAFrame(() => this.render());
    this.thumbs = new Map(); // job id -> its preview link, made once: a preview never changes
    this.rows = new Map();   // job id -> {state, tr, cells}
    this.details = new Map(); // job id -> its open details row
    this.open = [];          // ids of unfinished jobs, queue order
  }

  thumb(j) {
    if (!HAS_PREVIEW.has(j.state)) return null;
    let t = this.thumbs.get(j.id);
    if (!t) {
      t = el('a', { href: api.previewUrl(j.id), target: '_blank' },
        el('img', { class: 'thumb', src: api.previewUrl(j.id), alt: `preview of job ${j.id}`, loading: 'lazy' }));
      this.thumbs.set(j.id, t);
    }
    return t;
  }

  set(jobs) {
    this.jobs = new Map(jobs.map((j) => [j.id, j]));
    this.order = jobs.map((j) => j.id);
    this.schedule();
  }

  onJob(job) {
    if (!this.jobs.has(job.id)) this.order.push(job.id);
    this.jobs.set(job.id, job);
    this.schedule();
  }

  onProgress(ev) {
    const j = this.jobs.get(ev.job);
    if (!j) return;
    j.progress = ev.progress;
    if ('pits_done' in ev.progress) j.pits_done = ev.progress.pits_done;
    this.schedule();
  }

  async act(cmd, args) {
    try {
      await api.command(cmd, args);
      if (cmd === 'move') this.set(await api.jobs());
    } catch (e) {
      this.notify(`${cmd} job ${args.job}: ${e.message}`, true);
    }
  }

  // A job's row, made anew only when its state changes (its buttons do);
  // progress, ETA and times change in place, so a button never vanishes
  // under a pointer between press and release.
  row(j) {
    let r = this.rows.get(j.id);
    if (!r || r.state !== j.state) {
      const cells = Array.from({ length: 11 }, () => el('td'));
      r = { state: j.state, tr: el('tr', { 'data-job': j.id, 'data-state': j.state }, ...cells), cells };
      cells[0].textContent = String(j.id);
      cells[1].append(el('button', { class: 'link', title: 'details and metrics', onclick: () => this.toggle(j.id) }, j.name));
      cells[2].append(el('span', { class: `state ${j.state}` }, j.state));
      if (j.reason) cells[2].append(el('small', {}, ` ${j.reason}`));
      const preview = this.thumb(j);
      if (preview) cells[9].append(preview);
      cells[10].append(this.actions(j));
      this.rows.get(j.id)?.tr.replaceWith(r.tr);
      this.rows.set(j.id, r);
    }
    const p = j.progress || {};
    const done = FINISHED.has(j.state);
    const c = r.cells;
    if ('fraction' in p) {
      c[3].textContent = `${p.stage} ${(100 * p.fraction).toFixed(0)} %`;
    } else {
      let bar = c[3].querySelector('progress');
      if (!bar) {
        c[3].replaceChildren(bar = el('progress'), el('span'));
      }
      bar.max = Math.max(1, j.pits_total);
      bar.value = j.pits_done;
      c[3].lastChild.textContent = ` ${j.pits_done}/${j.pits_total}`;
    }
    c[4].textContent = p.eta_seconds != null && !done ? duration(p.eta_seconds)
      : j.state === 'planned' || j.state === 'awaiting_approval' ? `≈ ${duration(j.estimate_seconds)}` : '–';
    c[5].textContent = clock(j.created_usec);
    c[6].textContent = clock(j.started_usec);
    c[7].textContent = clock(j.finished_usec);
    // time on the machine (the daemon's run_seconds), not time in the queue
    c[8].textContent = j.run_seconds ? duration(j.run_seconds) : '–';
    return r.tr;
  }

  // A job's figures: what the planner measured, the estimate and the time it took.
  async toggle(id) {
    if (this.details.has(id)) {
      this.details.delete(id);
      this.schedule();
      return;
    }
    const tr = el('tr', { class: 'details', 'data-details': id }, el('td', { colspan: 11 }, 'loading…'));
    this.details.set(id, tr);
    this.schedule();
    try {
      const j = await api.job(id);
      const m = j.metrics || {}, pl = m.planner || {}, est = m.estimate || {}, ord = m.order || {};
      const took = j.finished_usec ? (j.finished_usec - j.created_usec) / 1e6 : null;
      const ran = j.run_seconds || null;
      const facts = [
        ['pits', `${j.pits_done} of ${j.pits_total} drilled`],
        ['plate', `${j.params.size} mm, ${j.params.material}, ${j.params.method}`],
        ['options', Object.entries(j.params.options || {}).map(([k, v]) => `${k} ${v}`).join(', ') || 'defaults'],
        ['estimate', est.total_s != null ? `${duration(est.total_s)} (cutting ${duration(est.cutting_s)}, travel ${duration(est.travel_s)})` : '–'],
        ['took', took != null ? `${duration(took)} from submit to ${j.state}${ran ? `, ${duration(ran)} of it on the machine` : ''}` : '–'],
        ['drilling path', ord.length_mm != null ? `${ord.length_mm.toFixed(0)} mm (${ord.ratio.toFixed(3)} × the bound)` : '–'],
        ['image error', pl.rmse != null ? `rmse ${pl.rmse.toFixed(4)}, as seen ${pl['rmse_eye_0.5']?.toExponential(2) ?? '–'}, SSIM ${pl['ssim_eye_0.5']?.toFixed(4) ?? '–'}` : '–'],
      ];
      tr.firstChild.replaceChildren(el('dl', { class: 'facts' }, ...facts.flatMap(([k, v]) => [el('dt', {}, k), el('dd', {}, v)])));
    } catch (e) {
      tr.firstChild.textContent = `job ${id}: ${e.message}`;
    }
  }

  // Queue positions are looked up when a button is pressed: the order may
  // have changed since the row was made.
  actions(j) {
    const box = el('span', { class: 'actions' });
    if (FINISHED.has(j.state)) return box;
    const position = () => this.open.indexOf(j.id) + 1;
    box.append(
      el('button', { title: 'earlier in the queue', onclick: () => this.act('move', { job: j.id, position: Math.max(1, position() - 1) }) }, '↑'),
      el('button', { title: 'later in the queue', onclick: () => this.act('move', { job: j.id, position: position() + 1 }) }, '↓'));
    if (j.state === 'awaiting_approval')
      box.append(el('button', { class: 'approve', onclick: () => this.act('approve', { job: j.id }) }, 'approve'));
    box.append(el('button', { class: 'danger cancel', onclick: () => confirm(`Cancel job ${j.id} (${j.name})?`) && this.act('cancel', { job: j.id }) }, 'cancel'));
    return box;
  }

  render() {
    // unfinished jobs first, in queue order; then the history, newest first
    const all = this.order.map((id) => this.jobs.get(id)).filter(Boolean);
    const open = all.filter((j) => !FINISHED.has(j.state));
    const history = all.filter((j) => FINISHED.has(j.state)).sort((a, b) => b.finished_usec - a.finished_usec);
    this.open = open.map((j) => j.id);
    const trs = [...open, ...history].flatMap((j) => [this.row(j), this.details.get(j.id)].filter(Boolean));
    const body = $('jobs');
    if (trs.length !== body.children.length || trs.some((tr, i) => body.children[i] !== tr)) body.replaceChildren(...trs);
  }
}
