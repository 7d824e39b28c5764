"""The owner of one C object, base of every handle class (Volume,
TransferFunction, Partition, Renderer, GLWarp, Server, Node, InSitu)."""


class _Handle:
    """Owner of one C object; freed by close(), on leaving a `with` block, or
    when garbage collected."""

    _destroy = None   # the C destroy function, set per subclass
    _ptr = None

    def close(self):
        """Free the C object now (idempotent)."""
        p = self._ptr
        self._ptr = None
        if p:
            self._free(p)

    def _free(self, p):
        """Destroy the C object p (subclasses whose library loads lazily override)."""
        type(self)._destroy(p)

    @property
    def closed(self):
        return not self._ptr

    def _handle(self):
        if not self._ptr:
            raise ValueError("operation on a closed spsw.%s" % type(self).__name__)
        return self._ptr

    def __enter__(self):
        self._handle()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
