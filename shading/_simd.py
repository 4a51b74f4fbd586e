"""Building blocks of the ``numba.extending.intrinsic`` functions that write the hottest
loops as LLVM vectors of four: the raster pass's innermost tests
(``rasterizer.tile_raster._test_row_four``, ``_test_four``) and the blends of RGBA texels
(``shading.textures._blend_four``, ``_weighted_sum``).

LLVM does not vectorise a loop over a pixel's few samples (a run-time count of 4 or 5 is
below its vector body's length), and it turns per-pixel selects into branches, which
mispredict on edge pixels; so the hottest tests are written as vector IR directly. A group
of four may reach past the entries it tests: the buffers have ``limits.ROW_PAD`` spare
entries, and the lanes past ``count`` store back what they read.
"""
from llvmlite import ir

__all__ = ["splat", "load_four", "lanes_below", "data_pointers"]

_I32 = ir.IntType(32)
_I64 = ir.IntType(64)


def splat(builder, value):
    """An LLVM vector of four copies of ``value``."""
    vector = ir.VectorType(value.type, 4)
    one = builder.insert_element(ir.Constant(vector, ir.Undefined), value, ir.Constant(_I32, 0))
    return builder.shuffle_vector(one, ir.Constant(vector, ir.Undefined),
                                  ir.Constant(ir.VectorType(_I32, 4), [0] * 4))


def load_four(builder, pointer, index, element):
    """The address of ``pointer[index]`` as a vector of four ``element``, and its value."""
    at = builder.bitcast(builder.gep(pointer, [index]), ir.VectorType(element, 4).as_pointer())
    return at, builder.load(at, align=4)


def lanes_below(builder, count):
    """Which of lanes 0 .. 3 are below ``count`` (an i64): a vector of four i1."""
    return builder.icmp_unsigned("<", ir.Constant(ir.VectorType(_I64, 4), [0, 1, 2, 3]),
                                 splat(builder, count))


def data_pointers(context, builder, signature, args, n):
    """The data pointers of an intrinsic's first ``n`` arguments (arrays)."""
    return [context.make_array(t)(context, builder, a).data
            for t, a in zip(signature.args[:n], args[:n])]
