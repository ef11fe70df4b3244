"""The linear blend skinning kernel in explicit vector instructions (numba intrinsic
emitting LLVM IR), for ``kernels.linear_blend``. Imported only once numba is.

Why not plain numba: written as scalar Python, the kernel ran ~50 million vertices/s on
one core whatever the dtype (measured on an AMD EPYC, AVX2), because LLVM vectorizes
neither across vertices (the bone reads are gathers it cannot bound) nor across a
matrix's 12 entries; float32 did the same scalar work as float64, and the streaming
bound of the same arrays is about 270 M/s a core. Here each vertex blends its bones'
matrices as vectors: a bone is stored column-major and padded to 4x4 (``column_bones``),
so one influence is a broadcast of its weight and 2 fused multiply-adds over 8 float32
lanes (4 over 4 float64 lanes), then a position is c0 px + c1 py + c2 pz + c3 on the
(x, y, z, pad) lanes of the columns. The frame loop runs outside the vertex loop (inside
it LLVM hoisted every frame's loads and spilled them), K = 4 and 8 are unrolled, and
those unrolled kernels skin four vertices side by side (``GROUP``).

The same bits as the scalar formula it replaced, on every x86-64 CPU: each lane holds
one output coordinate and goes through the same operations in the same order as
before (the influences accumulated in slot order from +0 with one fused multiply-add
each; x = fma(m02, pz, fma(m00, px, m01 py)) + m03; |n|² = fma(nz, nz, fma(nx, nx,
ny ny)); n / |n| as n (1 / |n|), a group's lengths in one vector). Lanes never mix,
so the vector width (AVX2, AVX-512 or SSE) cannot change a result, and ``llvm.fma`` is
fused on every target (a CPU without FMA computes it exactly in software), where
fast-math contraction would depend on the CPU. Results are in the vertex dtype; float64 weights with float32
vertices are rounded to float32 on loading, float32 weights with float64 vertices
widened (exactly).

A block of vertices with a slot whose index lies outside 0..B-1 is not skinned at all
(the kernel never reads past the bones) and sets the flag the kernel returns; the
caller then raises. A weight of 0 still multiplies its bone: the sum is unchanged for
any finite matrix (an accumulator never holds -0), as numpy's path computes it too.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

# Vertices a parallel task skins (all frames), so a thread's indices and weights stay in
# its cache across the frames of a chunk.
BLOCK = 512
# Vertices skinned side by side in the unrolled kernels: one vertex's blend is a chain of
# K dependent fused multiply-adds, so one at a time waits on their latency; four
# independent chains keep the FMA units busy (single core, AMD EPYC: ~85 -> ~115 M/s).
GROUP = 4
_I32, _I64 = ir.IntType(32), ir.IntType(64)


def column_bones(bone_matrices: np.ndarray, dtype) -> np.ndarray:
    """(F, B, 4, 4) of bone_matrices (..., B, 3|4, 4): each bone's (3, 4) part
    transposed, so that row j holds column j (x, y, z, 0), in ``dtype``."""
    matrices = np.asarray(bone_matrices)
    bone_count = matrices.shape[-3]
    columns = np.zeros(matrices.shape[:-3] + (bone_count, 4, 4), dtype)
    columns[..., :3] = np.swapaxes(matrices[..., :3, :], -1, -2)
    return columns.reshape((-1, bone_count, 4, 4))


def _int(value):
    return ir.Constant(_I64, value)


def _lane(index):
    return ir.Constant(_I32, index)


def _splat(builder, value, lanes):
    """<lanes x T> with every lane ``value``."""
    vector = ir.VectorType(value.type, lanes)
    single = builder.insert_element(ir.Constant(vector, ir.Undefined), value, _lane(0))
    return builder.shuffle_vector(single, ir.Constant(vector, ir.Undefined),
                                  ir.Constant(ir.VectorType(_I32, lanes), [0] * lanes))


def _lanes(builder, vector, first, count):
    """Lanes first..first+count-1 of ``vector``."""
    mask = ir.Constant(ir.VectorType(_I32, count), list(range(first, first + count)))
    return builder.shuffle_vector(vector, ir.Constant(vector.type, ir.Undefined), mask)


def _intrinsic_name(name, kind):
    """``llvm.<name>.f32``, or ``.v4f64`` for a vector: LLVM's overload suffix."""
    element = kind.element if isinstance(kind, ir.VectorType) else kind
    suffix = "f64" if element == ir.DoubleType() else "f32"
    if isinstance(kind, ir.VectorType):
        suffix = f"v{kind.count}{suffix}"
    return f"llvm.{name}.{suffix}"


def _call(builder, name, *operands):
    """An LLVM floating-point intrinsic (fma, sqrt) on scalars or vectors."""
    kind = operands[0].type
    function = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(kind, [kind] * len(operands)), _intrinsic_name(name, kind))
    return builder.call(function, list(operands))


def _fma(builder, a, b, c):
    return _call(builder, "fma", a, b, c)


def _load(builder, pointer, index):
    return builder.load(builder.gep(pointer, [index]))


def _load_vector(builder, pointer, index, kind):
    address = builder.bitcast(builder.gep(pointer, [index]), kind.as_pointer())
    return builder.load(address, align=1)


def _store3(builder, vector, pointer, index):
    """Lanes 0..2 of ``vector`` to pointer[index..index+2]."""
    for j in range(3):
        builder.store(builder.extract_element(vector, _lane(j)),
                      builder.gep(pointer, [builder.add(index, _int(j))]))


class _Arrays:
    """The kernel's arrays as data pointers (all C-contiguous, checked by the caller),
    their sizes and element types."""

    def __init__(self, context, builder, signature, arguments):
        arrays = [context.make_array(kind)(context, builder, value)
                  for kind, value in zip(signature.args[:7], arguments[:7])]
        (self.vertices, self.normals, self.indices, self.weights, self.bones,
         self.positions, self.skinned) = (array.data for array in arrays)
        shapes = [cgutils.unpack_tuple(builder, array.shape) for array in arrays]
        self.vertex_count = shapes[0][0]
        self.influences = shapes[2][1]
        self.frames, self.bone_count = shapes[4][0], shapes[4][1]
        self.with_normals = builder.icmp_signed("==", shapes[1][0], self.vertex_count)
        self.real = context.get_value_type(signature.args[0].dtype)
        self.weight = context.get_value_type(signature.args[3].dtype)
        self.unsigned = not signature.args[2].dtype.signed
        # 16 matrix entries a bone: 2 vectors of 8 float32, or 4 of 4 float64.
        self.lanes = 8 if self.real == ir.FloatType() else 4
        self.vector = ir.VectorType(self.real, self.lanes)


def _influence(builder, arrays, slot, frame_bones, accumulators):
    """accumulators + w M of one slot (a flat index into indices and weights), its bone
    known to be in range."""
    a = arrays
    raw = _load(builder, a.indices, slot)
    bone = builder.zext(raw, _I64) if a.unsigned else builder.sext(raw, _I64)
    weight = _load(builder, a.weights, slot)
    if a.weight == ir.DoubleType() and a.real == ir.FloatType():
        weight = builder.fptrunc(weight, a.real)
    elif a.weight != a.real:
        weight = builder.fpext(weight, a.real)  # exact: float32 weights, float64 vertices
    weights = _splat(builder, weight, a.lanes)
    start = builder.mul(builder.add(frame_bones, bone), _int(16))
    return [_fma(builder, weights,
                 _load_vector(builder, a.bones, builder.add(start, _int(j * a.lanes)), a.vector),
                 accumulator)
            for j, accumulator in enumerate(accumulators)]


def _blend(builder, arrays, vertex, frame, influences):
    """The vertex's blended matrix in ``frame`` as its 4 columns <4 x T>. influences: K
    when unrolled, else 0 (a loop)."""
    a = arrays
    frame_bones = builder.mul(frame, a.bone_count)
    zero = [ir.Constant(a.vector, None)] * (16 // a.lanes)
    if influences:
        first = builder.mul(vertex, _int(influences))
        accumulators = zero
        for k in range(influences):
            accumulators = _influence(builder, a, builder.add(first, _int(k)), frame_bones,
                                      accumulators)
    else:
        first = builder.mul(vertex, a.influences)
        slots = [cgutils.alloca_once_value(builder, value) for value in zero]
        with cgutils.for_range(builder, a.influences) as loop:
            blended = _influence(builder, a, builder.add(first, loop.index), frame_bones,
                                 [builder.load(s) for s in slots])
            for slot, value in zip(slots, blended):
                builder.store(value, slot)
        accumulators = [builder.load(s) for s in slots]
    return [_lanes(builder, accumulators[(4 * c) // a.lanes], (4 * c) % a.lanes, 4)
            for c in range(4)]


def _linear(builder, columns, pointer, index):
    """c2 z + (c0 x + c1 y) for the vector (x, y, z) at pointer[index..], as the
    scalar formula rounds it: fma(c2, z, fma(c0, x, c1 y))."""
    x, y, z = (_splat(builder, _load(builder, pointer, builder.add(index, _int(j))), 4)
               for j in range(3))
    return _fma(builder, columns[2], z, _fma(builder, columns[0], x, builder.fmul(columns[1], y)))


def _units(builder, arrays, vectors):
    """Each vector (1 / |vector|), or the vector itself where its length is 0 or NaN.
    The lengths of all the vectors are one vector (a lane each), so one square root and
    one division serve a group: lane by lane the scalar formula's operations, the same bits."""
    count = len(vectors)
    kind = ir.VectorType(arrays.real, count)

    def gathered(j):
        lanes = ir.Constant(kind, ir.Undefined)
        for i, vector in enumerate(vectors):
            lanes = builder.insert_element(lanes, builder.extract_element(vector, _lane(j)), _lane(i))
        return lanes

    x, y, z = (gathered(j) for j in range(3))
    length = _call(builder, "sqrt", _fma(builder, z, z, _fma(builder, x, x, builder.fmul(y, y))))
    one = _splat(builder, ir.Constant(arrays.real, 1.0), count)
    positive = builder.fcmp_ordered(">", length, ir.Constant(kind, None))
    scale = builder.select(positive, builder.fdiv(one, length), one)
    return [builder.fmul(vector, _splat(builder, builder.extract_element(scale, _lane(i)), 4))
            for i, vector in enumerate(vectors)]


def _skin_vertices(builder, arrays, first, count, frame, influences, normals):
    """Positions (and with ``normals`` the normals) of vertices first..first+count-1 in
    one frame, written. Every result is computed before the first store: LLVM cannot
    move a load of the bones above a store it cannot prove apart from them, so this is
    what lets the vertices' independent chains of fused multiply-adds overlap."""
    a = arrays
    targets, positions, directions = [], [], []
    for vertex in (builder.add(first, _int(i)) for i in range(count)):
        columns = _blend(builder, a, vertex, frame, influences)
        source = builder.mul(vertex, _int(3))
        targets.append(builder.mul(builder.add(builder.mul(frame, a.vertex_count), vertex), _int(3)))
        positions.append(builder.fadd(_linear(builder, columns, a.vertices, source), columns[3]))
        if normals:
            directions.append(_linear(builder, columns, a.normals, source))
    for target, position in zip(targets, positions):
        _store3(builder, position, a.positions, target)
    if normals:
        for target, normal in zip(targets, _units(builder, a, directions)):
            _store3(builder, normal, a.skinned, target)


def _skin_range(builder, arrays, first, stop, frame, influences, normals):
    """Vertices first..stop-1 in one frame: GROUP at a time while GROUP remain (with the
    slots unrolled), then one at a time."""
    group = GROUP if influences else 1
    groups = builder.udiv(builder.sub(stop, first), _int(group))
    with cgutils.for_range(builder, groups) as loop:
        start = builder.add(first, builder.mul(loop.index, _int(group)))
        _skin_vertices(builder, arrays, start, group, frame, influences, normals)
    rest = builder.add(first, builder.mul(groups, _int(group)))
    with cgutils.for_range(builder, builder.sub(stop, rest)) as loop:
        _skin_vertices(builder, arrays, builder.add(rest, loop.index), 1, frame, influences,
                       normals)


def _largest_index(builder, arrays, first, stop):
    """The largest bone index of vertices first..stop-1, unsigned (a negative int32 is
    larger than any bone): a plain reduction LLVM vectorizes, so that the vertex loop
    needs no test of its own (~15% of its instructions)."""
    a = arrays
    largest = cgutils.alloca_once_value(builder, _int(0))
    start = builder.mul(first, a.influences)
    with cgutils.for_range(builder, builder.sub(builder.mul(stop, a.influences), start)) as loop:
        raw = _load(builder, a.indices, builder.add(start, loop.index))
        bone = builder.zext(raw, _I64) if a.unsigned else builder.sext(raw, _I64)
        current = builder.load(largest)
        builder.store(builder.select(builder.icmp_unsigned(">", bone, current), bone, current),
                      largest)
    return builder.load(largest)


@intrinsic
def _skin_block(typingctx, vertices, normals, indices, weights, bones, positions, skinned,
                start, stop, influences):
    """Skin vertices start..stop-1 in every frame; -> 0, or 1 (and nothing written) if
    any of their slots names a bone out of range. influences: a literal K to unroll, or
    0 for any K."""
    if not isinstance(influences, types.IntegerLiteral):
        return None  # numba retries with the literal's own type
    unrolled = influences.literal_value
    signature = types.intp(vertices, normals, indices, weights, bones, positions, skinned,
                           types.intp, types.intp, influences)

    def codegen(context, builder, signature, arguments):
        arrays = _Arrays(context, builder, signature, arguments)
        first, stop = arguments[7], arguments[8]
        bad = builder.icmp_unsigned(">=", _largest_index(builder, arrays, first, stop),
                                    arrays.bone_count)
        with builder.if_then(builder.not_(bad), likely=True):
            # One vertex loop with normals and one without, chosen once per block.
            with builder.if_else(arrays.with_normals, likely=True) as (normals, plain):
                for branch, with_normals in ((normals, True), (plain, False)):
                    with branch:
                        with cgutils.for_range(builder, arrays.frames) as frame:
                            _skin_range(builder, arrays, first, stop, frame.index, unrolled,
                                        with_normals)
        return builder.zext(bad, _I64)

    return signature, codegen


def _lbs_blocks(vertices, normals, indices, weights, bones, positions, skinned):
    """vertices (V, 3), normals (V, 3) or (0, 3), indices and weights (V, K), bones
    (F, B, 4, 4) from ``column_bones`` -> positions and skinned (F, V, 3) (or (F, 0, 3)),
    in parallel blocks of BLOCK vertices. Returns the number of blocks with a bone index
    out of range (those are left unwritten). K = 4 and 8 (the usual counts) run with the
    slot loop unrolled, ~25% faster than the loop."""
    count, influences = indices.shape
    bad = 0
    for block in numba.prange((count + BLOCK - 1) // BLOCK):
        start, stop = block * BLOCK, min(count, (block + 1) * BLOCK)
        if influences == 4:
            bad += _skin_block(vertices, normals, indices, weights, bones, positions, skinned,
                               start, stop, 4)
        elif influences == 8:
            bad += _skin_block(vertices, normals, indices, weights, bones, positions, skinned,
                               start, stop, 8)
        else:
            bad += _skin_block(vertices, normals, indices, weights, bones, positions, skinned,
                               start, stop, 0)
    return bad


def compile_kernel(**options):
    """The compiled ``_lbs_blocks`` (numba dispatcher) with numba ``options``. Its disk
    cache is keyed to this file, so a change here recompiles it."""
    return numba.njit(**options)(_lbs_blocks)
