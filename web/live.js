// A live-update stream (server-sent events) that keeps itself connected: EventSource retries a
// dropped connection by itself; when the server answered an error instead (it was restarting,
// say) the stream is closed for good, so we open a new one after a pause. `onStatus` hears
// "live", "reconnecting" or "closed".
export function liveStream(url, handlers, onStatus = () => {}) {
  let source = null, timer = null, stopped = false;
  const open = () => {
    if (stopped) return;
    source = new EventSource(url);
    source.onopen = () => onStatus('live');
    source.onerror = () => {
      if (stopped) return;
      onStatus('reconnecting');
      if (source.readyState === EventSource.CLOSED) {
        clearTimeout(timer);
        timer = setTimeout(open, 2000);
      }
    };
    for (const [name, fn] of Object.entries(handlers)) {
      source.addEventListener(name, (e) => {
        let data = {};
        try { data = JSON.parse(e.data); } catch { return; }
        fn(data);
      });
    }
  };
  open();
  return {
    close() {
      stopped = true;
      clearTimeout(timer);
      if (source) source.close();
      onStatus('closed');
    },
  };
}
