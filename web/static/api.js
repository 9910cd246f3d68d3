// api.js — the page's only way to pitmill-web (docs/web.md, "API").
//
// Every call is JSON; every state change carries the session's CSRF token
// in X-CSRF-Token (pitmill-web refuses a change without it). A refusal,
// pitmill-web's or the daemon's, comes back as {ok:false, error:{code,
// message}} and is thrown as an ApiError whose message is the daemon's
// own text, ready to show.

let csrf = null;

export class ApiError extends Error {
  constructor(status, code, message) {
    super(message);
    this.status = status;
    this.code = code;
  }
}

async function parse(response) {
  const type = response.headers.get('Content-Type') || '';
  if (!type.startsWith('application/json'))
    throw new ApiError(response.status, 'bad_reply', `pitmill-web answered ${response.status} without JSON`);
  const body = await response.json();
  if (!response.ok || body.ok === false) {
    const e = body.error || {};
    throw new ApiError(response.status, e.code || 'error', e.message || `HTTP ${response.status}`);
  }
  return body;
}

export async function call(method, path, body, headers = {}) {
  const init = { method, headers: { ...headers }, credentials: 'same-origin' };
  if (method !== 'GET') {
    if (csrf) init.headers['X-CSRF-Token'] = csrf;
    if (body instanceof Blob) {
      init.body = body;
    } else if (body !== undefined) {
      init.headers['Content-Type'] = 'application/json';
      init.body = JSON.stringify(body);
    }
  }
  return parse(await fetch(path, init));
}

export async function session() {
  const s = await call('GET', '/api/session');
  csrf = s.csrf;
  return s;
}

export async function login(user, password) {
  const s = await call('POST', '/api/login', { user, password });
  csrf = s.csrf;
  return s;
}

export const logout = () => call('POST', '/api/logout', {});

// A protocol command (hold, resume, cancel, approve, move, ...) with its arguments.
export const command = (name, args = {}) => call('POST', `/api/cmd/${name}`, args);

export const status = () => call('GET', '/api/status');
export const jobs = () => call('GET', '/api/jobs').then((r) => r.jobs);
export const job = (id) => call('GET', `/api/jobs/${id}`).then((r) => r.job);
export const pits = (id) => call('GET', `/api/jobs/${id}/pits`);
export const planOptions = () => call('GET', '/api/plan-options').then((r) => r.options);
export const previewUrl = (id) => `/api/jobs/${id}/preview.png`;

// The image as the body, the submit's arguments as ?params=JSON.
export function submit(file, params) {
  const q = new URLSearchParams({ params: JSON.stringify(params) });
  return call('POST', `/api/submit?${q}`, file, { 'Content-Type': file.type || 'application/octet-stream' });
}

// The daemon's events as they come: handlers[name](data). The browser
// reconnects by itself; every (re)connection starts with a `status`.
export function events(handlers, onLink) {
  const source = new EventSource('/api/events');
  for (const name of ['status', 'job', 'progress', 'pits', 'machine', 'alarm', 'queue', 'resync'])
    source.addEventListener(name, (e) => handlers[name]?.(JSON.parse(e.data)));
  source.onopen = () => onLink(true);
  source.onerror = () => onLink(false);
  return source;
}
