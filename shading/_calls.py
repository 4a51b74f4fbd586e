"""Calling a kernel by address: the callee stays out of the caller's compiled code.

A kernel that calls another by name links in the callee's whole call tree, and LLVM
optimises and compiles that tree again as part of the caller: a tree four calls deep is
compiled four times, once per variant of each caller. Called by address (an int64
argument, so both stay cacheable), a kernel is compiled once, on its own, and only when
something asks for its address: code for shadows or multisampling is not compiled for a
scene without them. The price is the call itself, with no inlining across it: Numba's
calling convention passes every field of every bundle as its own argument (~400 for the
shade pass), tens of nanoseconds, so it is for calls per tile or per batch (and per run
of fragments only on a feature's own path, such as multisampling), never per pixel. Only the Python side (``kernel_address``) knows
which compiled version an address names; ``call_site_types`` lets tests check that it
asked for exactly the types the callers pass.
"""
import threading

from llvmlite import ir
from numba import types
from numba._dispatcher import compute_fingerprint
from numba.core import cgutils
from numba.core.callconv import excinfo_t
from numba.extending import intrinsic

__all__ = ["call_address", "address_caller", "call_site_types", "mismatched_calls",
           "kernel_address", "by_argument_types", "is_built", "row_type"]


def _call_codegen(result_type):
    """Codegen of a call of the address in argument 0 with the members of the tuple in
    argument 1, in Numba's calling convention; the error status is dropped."""
    def codegen(context, builder, signature, llargs):
        arg_types = list(signature.args[1].types)
        cc = context.call_conv
        fn = builder.inttoptr(llargs[0],
                              cc.get_function_type(result_type, arg_types).as_pointer())
        ret_type = cc.get_return_type(result_type).pointee
        ret = cgutils.alloca_once(builder, ret_type)
        builder.store(cgutils.get_null_value(ret_type), ret)
        excinfo = cgutils.alloca_once(builder, ir.PointerType(excinfo_t), name="excinfo")
        values = [builder.extract_value(llargs[1], i) for i in range(len(arg_types))]
        packed = cc._get_arg_packer(arg_types).as_arguments(builder, values)
        builder.call(fn, [ret, excinfo] + list(packed))
        if result_type == types.none:
            return context.get_dummy_value()
        return context.get_returned_value(builder, result_type, builder.load(ret))
    return codegen


@intrinsic
def call_address(typingctx, address, args):
    """Call the Numba-compiled function at ``address`` (from ``worker_address``) with the
    members of the tuple ``args``, whose types must be exactly those it was compiled for;
    its return value and error status are dropped (kernels assume valid input)."""
    if not (isinstance(address, types.Integer) and isinstance(args, types.BaseTuple)):
        return None
    return types.none(address, args), _call_codegen(types.none)


#: Per kernel: what it returns, and the argument types at every call site of its
#: ``address_caller`` compiled in this process (for tests: ``call_site_types``).
_RETURNS = {}
_CALL_SITES = {}
#: Per kernel: the argument types ``kernel_address`` compiled it for, in this process.
_REQUESTED = {}


def address_caller(kernel, returns=types.none):
    """An intrinsic ``caller(address, args)`` for calling ``kernel`` by address (from
    ``kernel_address(kernel, ...)``) with the members of the tuple ``args``; it returns
    what the kernel returns, of Numba type ``returns``.

    Calling by address instead of by name keeps the kernel out of the caller's compiled
    code: it is compiled (or loaded from the cache) only when something asks for its
    address, once for all its callers. The arguments must have exactly the types it was
    compiled for; each call site's types are recorded, for ``call_site_types``."""
    _RETURNS[kernel] = returns
    sites = _CALL_SITES.setdefault(kernel, set())

    @intrinsic
    def caller(typingctx, address, args):
        if not (isinstance(address, types.Integer) and isinstance(args, types.BaseTuple)):
            return None
        sites.add(tuple(args.types))
        return returns(address, args), _call_codegen(returns)

    caller.__name__ = caller.__qualname__ = f"call_{kernel.py_func.__name__}"
    return caller


def call_site_types(kernel):
    """The argument types of every call of ``kernel``'s ``address_caller`` compiled in
    this process (a set of tuples)."""
    return set(_CALL_SITES.get(kernel, ()))


def mismatched_calls():
    """``(kernel name, argument types)`` for every address ``kernel_address`` gave out,
    in this process, for types that no compiled call site of that kernel's
    ``address_caller`` passes: empty when every address matches its callers (checked by
    the tests after compiling every variant; the callers must have been compiled, not
    loaded from the cache, in this process)."""
    return sorted((kernel.py_func.__qualname__, str(arg_types))
                  for kernel in _RETURNS for arg_types in _REQUESTED.get(kernel, ())
                  if arg_types not in _CALL_SITES[kernel])


class _Addresses:
    """Compiled kernels' addresses by their argument types, and what ``by_argument_types``
    built, by the fingerprint of the arguments' types (Numba's own dispatch key: ~7 us
    for stage 5's bundles, where ``numba.typeof`` takes 300)."""

    def __init__(self):
        self._lock = threading.RLock()
        self._known = {}

    def compiled(self, kernel, arg_types, return_type, hook=None):
        key = (kernel, arg_types)
        address = self._known.get(key)
        if address is None:
            with self._lock:
                if key in self._known:                  # another thread was first
                    return self._known[key]

                def compile():
                    kernel.compile(arg_types)           # or load it from the disk cache
                    compiled = kernel.overloads[arg_types]
                    name = kernel.py_func.__name__
                    got = compiled.signature.return_type
                    if got != return_type:
                        raise TypeError(f"{name} compiled for {arg_types} returns {got}, but "
                                        f"its address_caller expects {return_type}")
                    address = compiled.library.get_pointer_to_function(
                        compiled.fndesc.llvm_func_name)
                    if not address:
                        raise RuntimeError(f"no compiled code for {name}")
                    _REQUESTED.setdefault(kernel, set()).add(arg_types)
                    return address

                address = compile() if hook is None else hook(kernel, arg_types, compile)
                if address:                     # (0: the hook compiled nothing; not kept)
                    self._known[key] = address
        return address

    def is_built(self, owner, args, extra):
        return (owner, compute_fingerprint(args), extra) in self._known

    def built(self, owner, args, extra, build):
        key = (owner, compute_fingerprint(args), extra)
        value = self._known.get(key)
        if value is None:
            with self._lock:
                if key in self._known:
                    return self._known[key]
                value = build()
                self._known[key] = value
        return value


_ADDRESSES = _Addresses()


def kernel_address(kernel, arg_types, hook=None):
    """The address of ``kernel`` compiled for ``arg_types`` (a tuple of Numba types),
    for its ``address_caller`` (or ``call_address``) in another kernel. Compiles it, or
    loads it from the disk cache, on first use. The call's arguments must have exactly
    these types: cast scalars at the call (``np.int64(i)``); an array's type is
    ``numba.typeof`` of the array passed (``row_type`` for a row of one).

    ``hook``, if given, is called instead of compiling, as ``hook(kernel, arg_types,
    compile)``, and returns ``compile()`` (the address), or 0 to compile nothing (then
    nothing is kept: a later call compiles): for compiling in another process
    (``rasterizer.compile_ahead``)."""
    return _ADDRESSES.compiled(kernel, tuple(arg_types), _RETURNS.get(kernel, types.none),
                               hook)


def row_type(array_type):
    """The Numba type of ``a[i]`` in a kernel, for ``a`` of Numba type ``array_type``."""
    layout = "C" if array_type.layout == "C" else "A"
    return array_type.copy(ndim=array_type.ndim - 1, layout=layout)


def is_built(owner, args, extra=None):
    """Whether ``by_argument_types(owner, args, ..., extra)`` has built its value (in this
    process) for the types of ``args``."""
    return _ADDRESSES.is_built(owner, args, extra)


def by_argument_types(owner, args, build, extra=None):
    """``build()``, computed once for each set of types of ``args`` (a tuple) and value
    of ``extra`` (hashable) and kept: for what depends only on them, such as a table of
    ``kernel_address`` results."""
    return _ADDRESSES.built(owner, args, extra, build)
