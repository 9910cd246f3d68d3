// submit.js — an image in, a plan out, and the decision: the form (every
// option of `pitmill plan`, with its default shown), then the image beside
// the preview with pit count, estimate and contrast, and approve / change
// options / discard.
//
// The daemon checks every value and names a wrong one; the page only turns
// the form into the submit's arguments: numbers as numbers, words as
// strings, and an empty field left out so the default applies.

import * as api from './api.js';
import { duration, el } from './format.js';

const $ = (id) => document.getElementById(id);

// The submit's own arguments (docs/protocol.md, submit); their defaults are
// the daemon's [job] settings.
const JOB_PARAMS = [
  { name: 'name', kind: 'text', help: 'a name for the queue (default: the file name)' },
  { name: 'material', kind: 'text', help: 'the material file, e.g. wood' },
  { name: 'size', kind: 'text', help: 'plate size WxH in mm, e.g. 130x130', pattern: '\\d+(\\.\\d+)?x\\d+(\\.\\d+)?' },
  { name: 'pits', kind: 'whole', help: 'how many pits', lo: 1 },
  { name: 'lambda', kind: 'real', help: 'placement smoothness' },
  { name: 'method', kind: 'word', words: ['hex', 'paper', 'ccpd'], help: 'placement method' },
  { name: 'seed', kind: 'text', help: 'random seed (a whole number)' },
];

function defaultOf(help) {
  const m = /\(default:? ([^)]*)\)/.exec(help || '');
  return m ? m[1] : '';
}

function field(o) {
  const id = `opt-${o.name}`;
  const shown = defaultOf(o.help);
  let input;
  if (o.kind === 'word') {
    input = el('select', { id, name: o.name },
      el('option', { value: '' }, shown ? `default (${shown})` : 'default'),
      ...o.words.map((w) => el('option', { value: w }, w)));
  } else {
    input = el('input', {
      id, name: o.name, type: o.kind === 'text' ? 'text' : 'number', placeholder: shown || 'default',
      step: o.kind === 'whole' ? '1' : o.kind === 'real' ? 'any' : null,
      min: o.lo ?? null, max: o.hi ?? null, pattern: o.pattern ?? null,
    });
  }
  input.dataset.kind = o.kind;
  return el('label', { for: id }, el('span', { class: 'opt-name' }, o.flag ? `--${o.flag}` : o.name), input,
    el('small', {}, o.help));
}

function values(fieldset) {
  const out = {};
  for (const input of fieldset.querySelectorAll('input, select')) {
    const v = input.value.trim();
    if (v === '') continue;
    const kind = input.dataset.kind;
    out[input.name] = kind === 'real' || kind === 'whole' ? Number(v) : v;
  }
  return out;
}

export class Submit {
  constructor(notify) {
    this.notify = notify;
    this.file = null;
    this.reviewId = null;
    this.imageUrl = null;
    const drop = $('drop');
    drop.addEventListener('dragover', (e) => {
      e.preventDefault();
      drop.classList.add('over');
    });
    drop.addEventListener('dragleave', () => drop.classList.remove('over'));
    drop.addEventListener('drop', (e) => {
      e.preventDefault();
      drop.classList.remove('over');
      if (e.dataTransfer.files[0]) this.choose(e.dataTransfer.files[0]);
    });
    $('file').addEventListener('change', (e) => e.target.files[0] && this.choose(e.target.files[0]));
    $('submit-form').addEventListener('submit', (e) => {
      e.preventDefault();
      this.send();
    });
    $('approve').addEventListener('click', () => this.decide('approve'));
    $('discard').addEventListener('click', () => this.decide('discard'));
    $('change').addEventListener('click', () => this.decide('change'));
    $('job-params').append(...JOB_PARAMS.map(field));
  }

  async load() {
    const options = await api.planOptions();
    $('plan-options').append(...options.map(field));
  }

  choose(file) {
    if (!file.type.startsWith('image/'))
      this.notify(`${file.name} does not look like an image (${file.type || 'unknown type'}); the daemon decides`, true);
    this.file = file;
    $('drop-text').textContent = `${file.name} (${(file.size / 1024).toFixed(0)} KiB)`;
    $('submit-button').disabled = false;
    if (this.imageUrl) URL.revokeObjectURL(this.imageUrl);
    this.imageUrl = URL.createObjectURL(file);
  }

  async send() {
    if (!this.file) return;
    const params = values($('job-params'));
    params.name ??= this.file.name;
    const options = values($('plan-options'));
    if (Object.keys(options).length) params.options = options;
    $('submit-button').disabled = true;
    try {
      const r = await api.submit(this.file, params);
      this.review(r.job);
    } catch (e) {
      this.notify(`submit: ${e.message}`, true);
    } finally {
      $('submit-button').disabled = false;
    }
  }

  review(id) {
    this.reviewId = id;
    $('review').hidden = false;
    $('submit-form').hidden = true;
    $('review-id').textContent = id;
    $('review-image').src = this.imageUrl;
    $('review-preview').removeAttribute('src');
    for (const f of ['review-pits', 'review-estimate', 'review-contrast']) $(f).textContent = '–';
    $('review-state').textContent = 'queued';
    this.refresh();
  }

  async refresh() {
    const id = this.reviewId;
    if (!id) return;
    const job = await api.job(id).catch(() => null);
    if (job) this.onJob(job);
  }

  onProgress(ev) {
    if (ev.job === this.reviewId && ev.progress && 'fraction' in ev.progress)
      $('review-progress').textContent = `${ev.progress.stage} ${(100 * ev.progress.fraction).toFixed(0)} %`;
  }

  // A job event (or the job fetched afresh) for the job under review.
  async onJob(job) {
    if (job.id !== this.reviewId) return;
    $('review-state').textContent = job.state + (job.reason ? `: ${job.reason}` : '');
    $('review').dataset.state = job.state;
    $('approve').disabled = job.state !== 'awaiting_approval';
    const planned = !['queued', 'planning', 'failed', 'cancelled'].includes(job.state);
    if (planned && $('review-pits').textContent === '–') {
      $('review-progress').textContent = 'done';
      $('review-preview').src = api.previewUrl(job.id);
      $('review-pits').textContent = String(job.pits_total);
      $('review-estimate').textContent = `${duration(job.estimate_seconds)} on this daemon's machine`;
      api.pits(job.id).then((p) => {
        $('review-contrast').textContent = p.albedo_max != null
          ? `albedo ${p.albedo_min.toFixed(2)} – ${p.albedo_max.toFixed(2)} (depth up to ${p.depth_max.toFixed(2)} mm)` : '–';
      }).catch(() => {});
    }
  }

  async decide(what) {
    const id = this.reviewId;
    try {
      if (what === 'approve') {
        await api.command('approve', { job: id });
        this.notify(`job ${id} approved: it is in the queue`);
      } else {
        await api.command('cancel', { job: id });
        this.notify(`job ${id} discarded`);
      }
    } catch (e) {
      this.notify(`${what}: ${e.message}`, true);
      return;
    }
    this.reviewId = null;
    $('review').hidden = true;
    $('submit-form').hidden = false;
    if (what === 'approve' || what === 'discard') {
      this.file = null;
      $('drop-text').textContent = 'drop an image here, or choose one';
      $('submit-button').disabled = true;
    }
  }
}
