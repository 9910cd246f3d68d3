// live.js — the job on the machine: its plate with the drilled pits filling
// in, progress, ETA, the tool, and hold / resume / cancel.
//
// Hold acts on pointerdown (not on release, as a click would) and on the
// space bar anywhere on the page outside a text field: one request, which
// pitmill-web passes straight to the daemon.

import * as api from './api.js';
import { Plate } from './plate.js';
import { duration, mm } from './format.js';

const $ = (id) => document.getElementById(id);

export class Live {
  constructor(notify) {
    this.notify = notify;
    this.plate = new Plate($('plate'), $('tool'));
    this.jobId = null;
    this.loading = null;
    $('hold').addEventListener('pointerdown', (e) => {
      e.preventDefault();
      this.hold();
    });
    // keyboard users reach the button too (Enter); space is the page-wide key below
    $('hold').addEventListener('keydown', (e) => e.key === 'Enter' && this.hold());
    const spaceIsHold = (e) => {
      const t = e.target;
      return e.code === 'Space' &&
        !(t instanceof HTMLInputElement || t instanceof HTMLTextAreaElement || t instanceof HTMLSelectElement);
    };
    document.addEventListener('keydown', (e) => {
      if (!spaceIsHold(e)) return;
      e.preventDefault();
      if (!e.repeat) this.hold();
    });
    // A focused button (resume, after a click) would take the space's keyup
    // as a press of its own: the space is the hold key and nothing else.
    document.addEventListener('keyup', (e) => spaceIsHold(e) && e.preventDefault());
    $('resume').addEventListener('click', () => this.act('resume', this.jobId ? { job: this.jobId } : {}));
    $('cancel-live').addEventListener('click', () => {
      if (this.jobId && confirm(`Cancel job ${this.jobId}? The machine stops it safely.`))
        this.act('cancel', { job: this.jobId });
    });
  }

  hold() {
    this.act('hold', {});
  }

  async act(cmd, args) {
    try {
      await api.command(cmd, args);
    } catch (e) {
      this.notify(`${cmd}: ${e.message}`, true);
    }
  }

  // The job on the machine (a job object, or null) from status or events.
  async show(job) {
    $('live').classList.toggle('idle', !job);
    if (!job) {
      if (this.jobId !== null) this.plate.clear();
      this.jobId = null;
      $('live-title').textContent = '— nothing running';
      for (const id of ['live-pits', 'live-rate', 'live-eta', 'live-state']) $(id).textContent = '–';
      $('live-progress').value = 0;
      return;
    }
    $('live-title').textContent = `— job ${job.id}: ${job.name}`;
    $('live-state').textContent = job.state + (job.reason ? ` (${job.reason})` : '');
    $('live').dataset.state = job.state;
    if (job.id !== this.jobId) {
      this.jobId = job.id;
      this.pitsDone = 0;
      this.plate.clear();
      const id = job.id;
      this.loading = api.pits(id).then((plan) => {
        if (this.jobId === id) this.plate.setPlan(plan);
      }).catch((e) => this.notify(`the plate of job ${id}: ${e.message}`, true));
      await this.loading;
    }
    this.progress(job.progress && 'pits_done' in job.progress ? job.progress : job);
  }

  // {pits_done, pits_total, pits_per_second?, eta_seconds?}
  progress(p) {
    this.total = p.pits_total;
    if (p.pits_per_second !== undefined)
      $('live-rate').textContent = p.pits_per_second ? `${p.pits_per_second.toFixed(1)} pits/s` : '–';
    if (p.eta_seconds !== undefined || p.pits_per_second !== undefined)
      $('live-eta').textContent = p.eta_seconds != null ? duration(p.eta_seconds) : '–';
    this.done(p.pits_done);
  }

  // The drilled count only grows while a job is on the machine; the
  // journal's `pits` events and the `progress` events both carry it, and
  // either may be the newer, so the larger wins.
  done(n) {
    this.pitsDone = Math.max(this.pitsDone ?? 0, n);
    const total = this.total ?? 0;
    this.plate.setDone(this.pitsDone);
    $('live-progress').max = Math.max(1, total);
    $('live-progress').value = this.pitsDone;
    $('live-pits').textContent = `${this.pitsDone} / ${total}`;
  }

  onProgress(ev) {
    if (ev.job === this.jobId && ev.progress && 'pits_done' in ev.progress) this.progress(ev.progress);
  }

  onPits(ev) {
    if (ev.job === this.jobId) this.done(ev.pits_done);
  }

  tool(machine) {
    const w = machine?.wpos;
    this.plate.setTool(w ? w[0] : null, w ? w[1] : null);
    $('live-tool').textContent = w ? `X ${mm(w[0])}  Y ${mm(w[1])}  Z ${mm(w[2])}` : '–';
  }
}
