"""A bounded MJPEG-over-HTTP server on 127.0.0.1, in a thread: a local stand-in for a boat's IP camera.

``GET /stream.mjpg`` sends ``multipart/x-mixed-replace`` JPEG frames (as IP cameras and
``mjpg-streamer`` do, and as FFmpeg reads them) at ``fps`` until ``max_frames`` have gone
out, the client leaves, or :meth:`MjpegServer.stop`; the server stops by itself after
``lifetime_s`` whatever happens.
"""

from __future__ import annotations

import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import numpy as np

BOUNDARY = "wasrframe"


def test_pattern(index: int, size=(96, 72)) -> np.ndarray:
    """A moving gradient (BGR) that JPEG keeps recognisable."""
    w, h = size
    x = np.linspace(0, 255, w, dtype=np.float32)[None, :]
    y = np.linspace(0, 255, h, dtype=np.float32)[:, None]
    frame = np.stack([np.broadcast_to(x, (h, w)), np.broadcast_to(y, (h, w)), np.full((h, w), (index * 37) % 256)], 2)
    return frame.astype(np.uint8)


class MjpegServer:
    def __init__(self, fps: float = 20.0, max_frames: int = 2000, lifetime_s: float = 120.0, size=(96, 72),
                 size_of=None):
        """``size_of(index)``: each frame's (width, height), for a stream whose size changes (else ``size``)."""
        self.fps, self.max_frames, self.size_of = fps, max_frames, size_of or (lambda index: size)
        self.sent = 0
        self._stopped = threading.Event()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # quiet
                pass

            def do_GET(self):
                if self.path != "/stream.mjpg":
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
                self.end_headers()
                index = 0
                try:
                    while index < server.max_frames and not server._stopped.is_set():
                        jpeg = cv2.imencode(".jpg", test_pattern(index, server.size_of(index)))[1].tobytes()
                        self.wfile.write(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: "
                                         f"{len(jpeg)}\r\n\r\n".encode() + jpeg + b"\r\n")
                        self.wfile.flush()
                        index += 1
                        server.sent += 1
                        time.sleep(1 / server.fps)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/stream.mjpg"
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self._timer = threading.Timer(lifetime_s, self.stop)
        self._timer.daemon = True

    def __enter__(self) -> MjpegServer:
        self._thread.start()
        self._timer.start()
        return self

    def stop(self) -> None:
        if not self._stopped.is_set():
            self._stopped.set()
            self.httpd.shutdown()
            self.httpd.server_close()

    def __exit__(self, *exc) -> None:
        self._timer.cancel()
        self.stop()
