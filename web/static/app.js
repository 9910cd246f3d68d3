// app.js — the console's start: the session (and a login where the console
// has accounts), then the parts of the page fed by the first fetches and the
// daemon's event stream (api.events). Which controls show follows the web
// user's role: a viewer sees everything and changes nothing.

import * as api from './api.js';
import { Live } from './live.js';
import { Machine } from './machine.js';
import { Queue } from './queue.js';
import { Submit } from './submit.js';

const $ = (id) => document.getElementById(id);

let messageTimer = null;
function notify(text, isError = false) {
  const m = $('message');
  m.textContent = text;
  m.hidden = false;
  m.classList.toggle('error', isError);
  clearTimeout(messageTimer);
  messageTimer = setTimeout(() => (m.hidden = true), isError ? 10000 : 4000);
}

let lastStatus = {};   // the daemon's status as last seen; machine events update its machine
const live = new Live(notify);
const machine = new Machine(notify);
machine.onMachine = (m) => {
  lastStatus = { ...lastStatus, machine: m };
  machine.show(lastStatus);
  live.tool(m);
};
const queue = new Queue(notify);
const submit = new Submit(notify);

function showRole(s) {
  const role = s.role;
  document.body.dataset.role = role;
  $('who').textContent = s.user ? `${s.user} (${role})` : role;
  $('logout').hidden = !s.accounts;
}

async function refreshAll() {
  const [status, jobs] = await Promise.all([api.status(), api.jobs()]);
  onStatus(status);
  queue.set(jobs);
}

function onStatus(status) {
  lastStatus = status;
  machine.show(status);
  live.show(status.job ?? null);
  live.tool(status.machine);
  if (status.connected === false) setLink(false, 'pitmill-web cannot reach pitmilld');
}

function setLink(up, why) {
  $('link').textContent = up ? 'live' : why || 'reconnecting…';
  $('link').dataset.up = up ? 'yes' : 'no';
}

function follow() {
  api.events({
    status: (s) => {
      if (s.connected) setLink(true);
      onStatus(s);
    },
    job: (ev) => {
      queue.onJob(ev.job);
      submit.onJob(ev.job);
      if (ev.job.id === live.jobId || ['running', 'held'].includes(ev.job.state)) live.show(ev.job);
    },
    progress: (ev) => {
      queue.onProgress(ev);
      live.onProgress(ev);
      submit.onProgress(ev);
    },
    pits: (ev) => live.onPits(ev),
    alarm: (ev) => machine.onAlarm(ev),
    machine: (ev) => machine.onMachine(ev.machine),
    queue: () => api.jobs().then((j) => queue.set(j)),
    resync: () => refreshAll(),
  }, (up) => setLink(up));
}

async function start() {
  const s = await api.session();
  showRole(s);
  if (s.role === 'none') {
    $('login').hidden = false;
    return;
  }
  $('console').hidden = false;
  await Promise.all([submit.load(), refreshAll()]);
  follow();
  document.body.dataset.ready = 'yes';
}

$('login').addEventListener('submit', async (e) => {
  e.preventDefault();
  const f = e.target;
  try {
    await api.login(f.user.value, f.password.value);
    location.reload();
  } catch (err) {
    $('login-error').textContent = err.message;
  }
});

$('logout').addEventListener('click', async () => {
  await api.logout().catch(() => {});
  location.reload();
});

start().catch((e) => notify(`cannot start the console: ${e.message}`, true));
