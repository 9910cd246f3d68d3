// queue.js — every job the daemon knows, in queue order: state, progress,
// ETA, times, previews of planned and finished ones, and move / approve /
// cancel. Events update one row's data; the table is redrawn at most once
// a frame.

import * as api from './api.js';
import { clock, duration, el, FINISHED } from './format.js';

const $ = (id) => document.getElementById(id);
const HAS_PREVIEW = new Set(['planned', 'awaiting_approval', 'running', 'held', 'stopped', 'completed']);

export class Queue {
  constructor(notify) {
    this.notify = notify;
    this.jobs = new Map();
    this.order = [];
    this.pending = false;
    this.thumbs = new Map(); // job id -> its preview link, made once: a preview never changes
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

  schedule() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.render();
    });
  }

  async act(cmd, args) {
    try {
      await api.command(cmd, args);
      if (cmd === 'move') this.set(await api.jobs());
    } catch (e) {
      this.notify(`${cmd} job ${args.job}: ${e.message}`, true);
    }
  }

  row(j, position) {
    const p = j.progress || {};
    const planning = 'fraction' in p;
    const bar = planning
      ? el('span', {}, `${p.stage} ${(100 * p.fraction).toFixed(0)} %`)
      : el('span', {}, el('progress', { max: Math.max(1, j.pits_total), value: j.pits_done }), ` ${j.pits_done}/${j.pits_total}`);
    const done = FINISHED.has(j.state);
    const took = j.finished_usec ? duration((j.finished_usec - j.created_usec) / 1e6) : '–';
    const eta = p.eta_seconds != null && !done ? duration(p.eta_seconds)
      : j.state === 'planned' || j.state === 'awaiting_approval' ? `≈ ${duration(j.estimate_seconds)}` : '–';
    const actions = el('span', { class: 'actions' });
    if (!done) {
      actions.append(
        el('button', { title: 'earlier in the queue', onclick: () => this.act('move', { job: j.id, position: Math.max(1, position - 1) }) }, '↑'),
        el('button', { title: 'later in the queue', onclick: () => this.act('move', { job: j.id, position: position + 1 }) }, '↓'));
      if (j.state === 'awaiting_approval')
        actions.append(el('button', { class: 'approve', onclick: () => this.act('approve', { job: j.id }) }, 'approve'));
      actions.append(el('button', { class: 'danger cancel', onclick: () => confirm(`Cancel job ${j.id} (${j.name})?`) && this.act('cancel', { job: j.id }) }, 'cancel'));
    }
    const preview = this.thumb(j);
    return el('tr', { 'data-job': j.id, 'data-state': j.state },
      el('td', {}, String(j.id)), el('td', {}, j.name),
      el('td', {}, el('span', { class: `state ${j.state}` }, j.state), j.reason ? el('small', {}, ` ${j.reason}`) : null),
      el('td', {}, bar), el('td', {}, eta), el('td', {}, clock(j.created_usec)), el('td', {}, clock(j.finished_usec)),
      el('td', {}, took), el('td', {}, preview), el('td', {}, actions));
  }

  render() {
    // unfinished jobs first, in queue order; then the history, newest first
    const all = this.order.map((id) => this.jobs.get(id)).filter(Boolean);
    const open = all.filter((j) => !FINISHED.has(j.state));
    const history = all.filter((j) => FINISHED.has(j.state)).sort((a, b) => b.finished_usec - a.finished_usec);
    $('jobs').replaceChildren(...open.map((j, i) => this.row(j, i + 1)), ...history.map((j) => this.row(j, 0)));
  }
}
