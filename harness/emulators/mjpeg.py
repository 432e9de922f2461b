"""The emulated endoscope as a network camera: MJPEG over HTTP on loopback.

`ciac-harness emulate` runs the emulators in their own process; the controller's real
`VideoCaptureSource` then opens `server.url` with `cv2.VideoCapture`, exactly as it
would open a lab camera's stream. The stream is the common `multipart/x-mixed-replace`
form (one JPEG per part, with Content-Type and Content-Length headers), which
OpenCV's FFMPEG backend reads. Each client gets the newest published frame when it is
ready for one: a slow client skips frames instead of queueing them, as a camera does.
The server binds 127.0.0.1 only.

`controls` adds switches beside the stream, for tests and experimenters on the same host:
`POST /NAME` with the value as its body (or `GET /NAME?VALUE`) calls `controls[NAME](VALUE)`;
a value the switch refuses (ValueError) answers 400 with the reason, a name not in
`controls` 404. `emulate --scenario` offers `occlusion` (full | off).
"""
from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import numpy as np

BOUNDARY = "ciacframe"
LOOPBACK = "127.0.0.1"


class _Stream:
    """The newest JPEG and its number, with a condition to wait for the next one."""

    def __init__(self) -> None:
        self.condition = threading.Condition()
        self.jpeg: bytes | None = None
        self.number = 0
        self.closed = False


class MjpegServer:
    """Serves published BGR images at http://127.0.0.1:<port>/stream.mjpg."""

    def __init__(self, port: int = 0, quality: int = 90, host: str = LOOPBACK,
                 controls: Mapping[str, Callable[[str], None]] | None = None) -> None:
        if host != LOOPBACK:
            raise ValueError(f"the endoscope stream serves loopback only ({LOOPBACK}), not {host!r}")
        if not 1 <= quality <= 100:
            raise ValueError(f"JPEG quality must be 1..100, got {quality}")
        self.quality = quality
        self.controls = dict(controls or {})
        self._stream = _Stream()
        self.clients_served = 0
        self._httpd = ThreadingHTTPServer((host, port), self._handler())
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, args=(0.05,), name="MjpegServer", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"http://{LOOPBACK}:{self._httpd.server_address[1]}/stream.mjpg"

    def control_url(self, name: str) -> str:
        """Where the switch `name` of `controls` answers."""
        return f"http://{LOOPBACK}:{self._httpd.server_address[1]}/{name}"

    def publish(self, image: np.ndarray) -> None:
        """Encode `image` (H x W x 3 uint8 BGR) once and offer it to every client."""
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if not ok:
            raise ValueError(f"could not JPEG-encode an image of shape {getattr(image, 'shape', None)}")
        with self._stream.condition:
            self._stream.jpeg, self._stream.number = buf.tobytes(), self._stream.number + 1
            self._stream.condition.notify_all()

    def close(self) -> None:
        with self._stream.condition:
            self._stream.closed = True
            self._stream.condition.notify_all()
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=2.0)

    def __enter__(self) -> "MjpegServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _handler(self) -> type[BaseHTTPRequestHandler]:
        server, stream = self, self._stream

        class Handler(BaseHTTPRequestHandler):
            def _control(self, value: str) -> None:
                name = self.path.split("?")[0].strip("/")
                switch = server.controls.get(name)
                if switch is None:
                    self.send_error(404, f"the stream is at /stream.mjpg, the switches at {sorted(server.controls)}")
                    return
                try:
                    switch(value.strip())
                except ValueError as error:
                    self.send_error(400, str(error))
                    return
                body = f"{name} {value.strip()}\n".encode()
                self.send_response(200)
                self.send_header("Content-Type", "text/plain")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def do_POST(self) -> None:  # noqa: N802
                length = int(self.headers.get("Content-Length") or 0)
                self._control(self.rfile.read(min(length, 64)).decode("ascii", "replace"))

            def do_GET(self) -> None:  # noqa: N802 (http.server's name)
                path, _, query = self.path.partition("?")
                if path != "/stream.mjpg":
                    self._control(query)
                    return
                self.send_response(200)
                self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
                self.send_header("Cache-Control", "no-cache")
                self.end_headers()
                server.clients_served += 1
                sent = 0
                while True:
                    with stream.condition:
                        stream.condition.wait_for(lambda: stream.closed or stream.number > sent, timeout=1.0)
                        if stream.closed:
                            return
                        if stream.number <= sent or stream.jpeg is None:
                            continue
                        jpeg, sent = stream.jpeg, stream.number
                    head = f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n".encode()
                    try:
                        self.wfile.write(head + jpeg + b"\r\n")
                        self.wfile.flush()
                    except (BrokenPipeError, ConnectionResetError):
                        return

            def log_message(self, format: str, *args: object) -> None:  # quiet: the harness logs its own way
                return

        return Handler
