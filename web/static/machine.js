// machine.js — the controller as the daemon reports it: state, position,
// feed, spindle, and an alarm with what to do about it.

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

export class Machine {
  constructor() {
    this.lastAlarm = null;
  }

  show(status) {
    const m = status.machine || {};
    const facts = $('machine-facts');
    const rows = [
      ['state', m.connected === false ? `${m.state} (not connected)` : m.state],
      ['driver', [m.driver, m.device].filter(Boolean).join(' on ') || '–'],
      ['firmware', m.firmware || '–'],
      ['work position', m.wpos ? m.wpos.map(mm).join('  ') : '–'],
      ['feed', m.feed != null ? `${m.feed.toFixed(0)} mm/min` : '–'],
      ['spindle', status.spindle?.state ?? (m.spindle != null ? `${m.spindle.toFixed(0)} rpm` : '–')],
      ['queue', status.queue ? (status.queue.paused ? `paused: ${status.queue.reason}` : `${status.queue.waiting} waiting`) : '–'],
    ];
    facts.replaceChildren(...rows.flatMap(([k, v]) => [el('dt', {}, k), el('dd', {}, String(v ?? '–'))]));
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
