// machine.js — the controller as the daemon reports it (state, positions,
// feed, spindle, an alarm with what to do about it, the daemon's own word on
// what comes next) and the operator's controls between jobs: unlock, home,
// a jog pad, work zero, and "fresh plate loaded". Each control is one
// `machine` (or `ready`) command; the daemon refuses what the machine's
// state does not allow and says why, and the page shows that.
//
// The jog pad moves by the chosen step from the work position last
// reported, with `goto` on that one axis: the daemon lifts to the safe
// height before any XY move from below it, so a step never drags the tool
// across the plate. "hold" mode jogs continuously while the button is
// held: the start (`jog`, continuous) goes out on pointer-down, a keep-alive
// every 100 ms while held, and `jog_stop` on release, on leaving the
// button, or when the page loses focus; pitmill-web ends a jog whose
// keep-alive stops coming (web/jog.h), so a vanished page cannot leave the
// machine moving. The stop is sent only once the start has been answered,
// so it can never overtake it. Z touch-off probes down onto the touch
// plate (`probe`); "Z = 0 here" is the manual one.

import * as api from './api.js';
import { el, mm } from './format.js';

const $ = (id) => document.getElementById(id);

// GRBL's alarm codes, and what the operator does next.
const ALARMS = {
  1: ['hard limit: a limit switch tripped', 'check the axis and the plate, then unlock ($X) and home; the position is lost'],
  2: ['soft limit: a move would leave the envelope', 'check the work zero and the job size, then unlock ($X)'],
  3: ['reset while moving: the position may be lost', 'home, or set the work zero again, before resuming'],
  4: ['probe fail: the probe was already touching', 'clear the probe, then try the touch-off again'],
  5: ['probe fail: the probe never touched', 'move closer to the plate, check the probe wiring, try again'],
  6: ['homing failed: reset during homing', 'home again'],
  7: ['homing failed: the door opened', 'close the door, home again'],
  8: ['homing failed: the switch did not clear on pull-off', 'check the switch and $27 (pull-off), home again'],
  9: ['homing failed: no switch found', 'check the switch wiring and $130-$132 (travel), home again'],
  10: ['homing failed: the second switch did not trip', 'check the limit switches, home again'],
};

export function alarmAdvice(code, text) {
  const a = ALARMS[code];
  return a ? { what: a[0], todo: a[1] } : { what: text || `alarm ${code}`, todo: 'see the controller manual, then unlock ($X)' };
}

const STEPS = [0.01, 0.1, 1, 10, 'hold'];
const KEEPALIVE_MS = 100;

export class Machine {
  constructor(notify) {
    this.notify = notify;
    this.lastAlarm = null;
    this.wpos = null;
    this.step = 1;
    this.buildControls();
  }

  // The daemon takes one machine request at a time and answers once the
  // controller has done it, with the machine's state after it: requests are
  // sent one after another in the order pressed (three presses of a jog
  // button are three steps), each with its arguments made when its turn
  // comes, from the position the last answer reported.
  act(what, cmd, makeArgs) {
    this.chain = (this.chain ?? Promise.resolve()).then(async () => {
      try {
        const r = await api.command(cmd, typeof makeArgs === 'function' ? makeArgs() : makeArgs);
        if (r.machine) this.onMachine?.(r.machine);
      } catch (e) {
        this.notify(`${what}: ${e.message}`, true);
      }
    });
    return this.chain;
  }

  jog(axis, sign) {
    const what = `jog ${axis.toUpperCase()}${sign > 0 ? '+' : '-'}`;
    if (!this.wpos) {
      this.notify(`${what}: the machine has not reported a position yet`, true);
      return;
    }
    const i = 'xyz'.indexOf(axis), step = this.step;
    this.act(what, 'machine', () => ({ action: 'goto', [axis]: Math.round((this.wpos[i] + sign * step) * 1000) / 1000 }));
  }

  // Hold mode: runs while the button is held.
  startJog(axis, sign) {
    if (this.jogging) return;
    const what = `jog ${axis.toUpperCase()}${sign > 0 ? '+' : '-'}`;
    const feed = Number(document.getElementById('jog-feed').value);
    const args = { action: 'jog', continuous: true, [axis]: sign };
    if (feed > 0) args.feed = feed;
    const started = api.command('machine', args).then(() => {
      this.keepalive = setInterval(() => api.call('POST', '/api/jog/alive', {}).catch(() => this.stopJog()), KEEPALIVE_MS);
      return true;
    }, (e) => {
      this.notify(`${what}: ${e.message}`, true);
      return false;
    });
    this.jogging = started;
  }

  stopJog() {
    const started = this.jogging;
    if (!started) return;
    this.jogging = null;
    clearInterval(this.keepalive);
    started.then((ran) => ran && api.command('machine', { action: 'jog_stop' })
      .then((r) => r.machine && this.onMachine?.(r.machine))
      .catch((e) => this.notify(`jog stop: ${e.message}`, true)));
  }

  buildControls() {
    const b = (label, title, fn, cls) => el('button', { title, class: cls, onclick: fn }, label);
    const jogButton = (axis, sign) => {
      const button = b(`${axis.toUpperCase()}${sign > 0 ? '+' : '−'}`, `jog ${axis.toUpperCase()} by the step, or while held`,
        () => this.step !== 'hold' && this.jog(axis, sign), `jog jog-${axis}${sign > 0 ? 'p' : 'm'}`);
      button.addEventListener('pointerdown', (e) => {
        if (this.step !== 'hold') return;
        button.setPointerCapture?.(e.pointerId);
        this.startJog(axis, sign);
      });
      for (const ev of ['pointerup', 'pointercancel', 'lostpointercapture', 'pointerleave']) button.addEventListener(ev, () => this.stopJog());
      return button;
    };
    window.addEventListener('blur', () => this.stopJog());
    document.addEventListener('visibilitychange', () => document.hidden && this.stopJog());
    const steps = el('div', { class: 'steps', role: 'radiogroup', 'aria-label': 'jog step' },
      ...STEPS.map((s) => el('label', {}, el('input', {
        type: 'radio', name: 'jog-step', value: s, checked: s === this.step,
        onchange: () => (this.step = s),
      }), s === 'hold' ? ' hold to move' : ` ${s} mm`)),
      el('label', {}, 'at ', el('input', { id: 'jog-feed', type: 'number', min: 1, max: 50000, step: 'any', placeholder: 'default', class: 'feed' }), ' mm/min'));
    const pad = el('div', { class: 'jog-pad' },
      el('span'), jogButton('y', 1), el('span'), jogButton('z', 1),
      jogButton('x', -1), el('span', { class: 'jog-center' }, 'XY'), jogButton('x', 1), el('span'),
      el('span'), jogButton('y', -1), el('span'), jogButton('z', -1));
    $('machine-controls').replaceChildren(
      el('div', { class: 'row' },
        b('unlock', 'clear an alarm ($X); the machine keeps its position', () => this.act('unlock', 'machine', { action: 'unlock' }), 'unlock'),
        b('home', 'home the machine ($H)', () => this.act('home', 'machine', { action: 'home' }), 'home')),
      el('h3', {}, 'Jog'), steps, pad,
      el('h3', {}, 'Work zero'),
      el('div', { class: 'row' },
        b('X Y = 0 here', 'set the work zero of X and Y to the tool\'s position', () => this.act('zero X Y', 'machine', { action: 'zero', axes: 'xy' }), 'zero-xy'),
        b('Z touch-off (probe)', 'probe down onto the touch plate; Z 0 becomes the surface it lies on', () => this.act('Z touch-off', 'machine', { action: 'probe' }), 'probe'),
        b('Z = 0 here', 'with the tool just touching the plate\'s surface (jog down onto it), make that Z 0', () => this.act('zero Z', 'machine', { action: 'zero', axes: 'z' }), 'zero-z')),
      el('h3', {}, 'Plate'),
      el('div', { class: 'row' },
        b('fresh plate loaded', 'a new plate is on the machine: the next job may start', () => this.act('fresh plate', 'ready', {}), 'ready')));
  }

  show(status) {
    const m = status.machine || {};
    const facts = $('machine-facts');
    this.wpos = m.wpos ?? null;
    const q = status.queue || {};
    const rows = [
      ['state', m.connected === false ? `${m.state} (not connected)` : m.state + (m.request ? ` (${m.request}…)` : '')],
      ['driver', [m.driver, m.device].filter(Boolean).join(' on ') || '–'],
      ['firmware', m.firmware || '–'],
      ['work position', m.wpos ? m.wpos.map(mm).join('  ') : '–'],
      ['machine position', m.mpos ? m.mpos.map(mm).join('  ') : '–'],
      ['homing', m.homing == null ? '–' : m.homing ? 'enabled ($22=1)' : 'off ($22=0)'],
      ['feed', m.feed != null ? `${m.feed.toFixed(0)} mm/min` : '–'],
      ['spindle', status.spindle?.state ?? (m.spindle != null ? `${m.spindle.toFixed(0)} rpm` : '–')],
      ['queue', status.queue ? (q.paused ? `paused: ${q.reason}` : `${q.waiting} waiting`) : '–'],
      ['plate', !q.plate_cycle ? '–' : q.plate_used_by ? `used by job ${q.plate_used_by}: load a fresh one` : 'fresh'],
    ];
    facts.replaceChildren(...rows.flatMap(([k, v]) => [el('dt', {}, k), el('dd', {}, String(v ?? '–'))]));
    $('machine-next').textContent = status.next ? `Next: ${status.next}` : '';
    $('machine-wpos').textContent = m.wpos ? m.wpos.map(mm).join('  ') : '–';
    $('machine-state').textContent = `machine: ${m.state ?? '?'}`;
    $('machine-state').dataset.state = m.state ?? '';
    const alarm = m.state === 'alarm' ? (this.lastAlarm ?? { code: m.alarm, text: '' }) : null;
    this.showAlarm(alarm);
  }

  onAlarm(ev) {
    this.lastAlarm = ev;
    this.showAlarm(ev);
  }

  showAlarm(ev) {
    const box = $('alarm');
    box.hidden = !ev;
    if (!ev) return;
    const a = alarmAdvice(ev.code, ev.text);
    box.replaceChildren(el('strong', {}, `ALARM ${ev.code ?? ''}: ${a.what}`), el('p', {}, `What to do: ${a.todo}`));
  }
}
