// A live-update stream (server-sent events) that keeps itself connected: EventSource retries a
// dropped connection by itself; when the server answered an error instead (it was restarting,
// say) the stream is closed for good, so we open a new one after a pause. `onStatus` hears
// "live", "reconnecting" or "closed".
import { api } from './api.js';

export function liveStream(url, handlers, onStatus = () => {}) {
  let source = null, timer = null, stopped = false;
  const stop = () => {
    stopped = true;
    clearTimeout(timer);
    if (source) source.close();
    onStatus('closed');
  };
  const open = () => {
    if (stopped) return;
    source = new EventSource(url);
    source.onopen = () => onStatus('live');
    source.onerror = async () => {
      if (stopped) return;
      onStatus('reconnecting');
      if (source.readyState !== EventSource.CLOSED) return;  // EventSource retries by itself
      // An error answer, not a dropped connection: a server restarting, or a session that ended
      // (the probe's 401 sends the page to sign in) or a project that is gone.
      try {
        await api.get('/api/v1/me');
      } catch (e) {
        if (e.status === 401 || e.status === 403) return stop();
      }
      clearTimeout(timer);
      timer = setTimeout(open, 2000);
    };
    const all = { ...handlers, 'signed-out': () => {
      stop();
      window.dispatchEvent(new CustomEvent('yafrid:signed-out'));
    } };
    for (const [name, fn] of Object.entries(all)) {
      source.addEventListener(name, (e) => {
        let data = {};
        try { data = JSON.parse(e.data); } catch { return; }
        fn(data);
      });
    }
  };
  open();
  return { close: stop };
}
