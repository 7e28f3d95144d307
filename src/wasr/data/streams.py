"""Reading a stream (an FFmpeg URL: MJPEG over HTTP, RTSP, HLS...) by PyAV, each frame's size checked as it comes.

OpenCV's capture scales every frame to the size the stream had when it was opened, and decodes
whatever arrives: a frame of another size would be silently rescaled, and one over the pixel
limit decoded.  Here each frame's size is read before it is used: a JPEG packet's from its header
before it is decoded (:mod:`wasr.image_header`), any other codec's from the decoded picture before
it is converted to RGB; a frame over the limit, or of another size than the stream's first, is
refused, naming the stream and the frame, and the stream ends there.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..image_header import HeaderError, header_size
from ..imageio import ImageError, check_pixels


class RefusedFrame(ImageError):
    """A stream's frame refused by its size: its ``index`` and the ``reason`` (the message past the frame's name)."""

    def __init__(self, url: str, index: int, reason: str):
        super().__init__(f"{url}, frame {index}: {reason}")
        self.index, self.reason = index, reason


class StreamReader:
    """The frames of the stream ``url``, opened (within ``timeout_s``) on construction; an :class:`ImageError`
    naming it when it cannot be.  ``size``: the (width, height) the stream states (None when it states none);
    ``fps``: its rate, when it gives a plausible one."""

    def __init__(self, url: str, timeout_s: float):
        import av

        self.url = url
        try:
            self._container = av.open(url, timeout=(timeout_s, timeout_s))
            self._stream = self._container.streams.video[0]
        except (av.error.FFmpegError, OSError, IndexError):
            raise ImageError(f"{url}: the stream cannot be opened (no server, a wrong path, or not a video "
                             "stream)") from None
        self._stream.thread_type = "AUTO"
        context = self._stream.codec_context
        self.size = (context.width, context.height) if context.width and context.height else None
        rate = self._stream.average_rate or self._stream.guessed_rate
        self.fps = float(rate) if rate and 0 < float(rate) <= 1000 else None
        self._first = self.size

    def _check(self, size: tuple[int, int], index: int) -> None:
        """Refuse a frame over the pixel limit, or of another size than the stream's first."""
        try:
            check_pixels(*size, "")
        except ImageError as e:
            raise RefusedFrame(self.url, index, str(e).removeprefix(": ")) from None
        if self._first is None:
            self._first = size
        elif size != self._first:
            raise RefusedFrame(self.url, index, f"{size[0]}x{size[1]} pixels, but the stream's frames were "
                               f"{self._first[0]}x{self._first[1]}; a stream whose frame size changes is not "
                               "rescaled: it ends here (restart it at one size)")

    def frames(self, keeps) -> Iterator[tuple[int, np.ndarray | None]]:
        """(index, RGB uint8 (H, W, 3)) of each frame, None for those ``keeps(index)`` leaves out (decoded, never
        converted); a :class:`RefusedFrame` for a frame refused by its size (see the module notes).  Ends when
        the stream closes or delivers nothing within the timeout."""
        import av

        index = 0
        jpeg = self._stream.codec_context.name == "mjpeg"
        try:
            for packet in self._container.demux(self._stream):
                if jpeg and packet.size:
                    try:
                        size = header_size(bytes(packet))
                    except HeaderError as e:
                        raise RefusedFrame(self.url, index, f"not a readable image ({e}); refused before "
                                           "decoding") from None
                    if size is not None:
                        self._check(size, index)
                for picture in packet.decode():
                    self._check((picture.width, picture.height), index)
                    yield index, picture.to_ndarray(format="rgb24") if keeps(index) else None
                    index += 1
        except (av.error.FFmpegError, OSError):  # closed, or nothing within the read timeout
            return

    def close(self) -> None:
        self._container.close()
