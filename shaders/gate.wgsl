// The gate, one thread first in every step: the halt word the step's kernels read
// (`halted()`) becomes the finite check's `status.step` as the steps before left it. A plain
// copy, so that every invocation of the step reads a plain word and not the atomic: naga's
// GLSL writes an atomic load as atomicOr(x, 0), a read-modify-write of one word by every
// invocation.

@compute @workgroup_size(1)
fn gate() {
    halt[0] = atomicLoad(&status.step);
}
