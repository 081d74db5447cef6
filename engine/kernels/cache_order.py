"""Load a kernel package's cached machine code callees first, as a compiling process does.

Why: numba links a callee's optimised IR into every caller and optimises it again there,
so a function that LLVM does not inline (pair_terms, wall_forces, touch_flags, ...) exists
as several copies of machine code: its own library's, optimised once, and one in each
caller's library, optimised twice. Under the kernels' fast-math flags the copies can round
differently. The JIT resolves a call to such a function to the first copy it loaded. A
process that compiles loads every callee's own library before its callers (a callee is
compiled first), so every call runs the once-optimised copy. A process that loads from
numba's on-disk cache loads only the functions Python calls, so their calls ran the copies
inside them, and a cached run stepped to other bits than a compiled one (the seed preset:
L = 0.4033 m against 0.40206 m). Loading every cached overload of the package, callees
before callers, before the first call, makes a cached process resolve as a compiling one.

It reads numba's cache index (numba.core.caching, 0.60-0.68); where those internals differ,
nothing is loaded ahead and each function loads on first call as before (`load_ahead`
returns 0).
"""

from __future__ import annotations

from types import ModuleType


def dispatchers(package: ModuleType) -> dict:
    """The package's compiled functions by name (those numba compiles on their own: an
    inline="always" function is inlined as numba IR and has no machine code of its own)."""
    from numba.core.registry import CPUDispatcher

    return {name: obj for name, obj in vars(package).items()
            if isinstance(obj, CPUDispatcher) and obj.targetoptions.get("inline", "never") != "always"}


def callees_first(functions: dict) -> list[str]:
    """Names in an order where every function comes after the package functions it calls
    (the globals its code names; depth-first post-order, so the order is deterministic)."""
    order: list[str] = []
    seen: set[str] = set()

    def visit(name: str) -> None:
        if name in seen:
            return
        seen.add(name)
        for callee in functions[name].py_func.__code__.co_names:
            if callee in functions:
                visit(callee)
        order.append(name)

    for name in sorted(functions):
        visit(name)
    return order


def cached_signatures(dispatcher) -> list:
    """The signatures numba's cache holds for this function's current code and this
    process's code generator (CPU, numba version)."""
    cache = dispatcher._cache
    index = cache._cache_file._load_index()
    codegen = dispatcher.targetctx.codegen()
    return [key[0] for key in index if key == cache._index_key(key[0], codegen)]


def load_ahead(package: ModuleType) -> int:
    """Load every cached overload of the package's functions, callees first; returns how
    many were loaded (0 where numba's cache internals are not the ones known here)."""
    functions = dispatchers(package)
    loaded = 0
    try:
        for name in callees_first(functions):
            dispatcher = functions[name]
            for sig in cached_signatures(dispatcher):
                # compile() finds the signature in the cache and loads it, with numba's own
                # bookkeeping (the overload, the user function its callers link)
                dispatcher.compile(sig)
                loaded += 1
    except (AttributeError, TypeError, ValueError):
        return 0
    return loaded
