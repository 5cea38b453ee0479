// Symmetric 3 x 3 blocks, for CG's block-Jacobi preconditioner and block descent's Newton
// steps (cpu::solve::Block, operation for operation).

// A symmetric 3 x 3 block: the diagonal (xx, yy, zz) and the rest (xy, xz, yz)
// (cpu::solve::Block).
struct Block {
    d: vec3<f32>,
    o: vec3<f32>,
}

// m + a n n^T + c I.
fn block_add_spring(m: Block, n: vec3<f32>, a: f32, c: f32) -> Block {
    return Block(m.d + ((a * n) * n + vec3<f32>(c)), m.o + a * vec3<f32>(n.x * n.y, n.x * n.z, n.y * n.z));
}

// The adjugate (as a block) of m.
fn block_adjugate(m: Block) -> Block {
    let a00 = m.d.y * m.d.z - m.o.z * m.o.z;
    let a11 = m.d.x * m.d.z - m.o.y * m.o.y;
    let a22 = m.d.x * m.d.y - m.o.x * m.o.x;
    let a01 = m.o.y * m.o.z - m.o.x * m.d.z;
    let a02 = m.o.x * m.o.z - m.o.y * m.d.y;
    let a12 = m.o.x * m.o.y - m.d.x * m.o.z;
    return Block(vec3<f32>(a00, a11, a22), vec3<f32>(a01, a02, a12));
}

// The determinant of m from its adjugate.
fn block_det(m: Block, adj: Block) -> f32 {
    return m.d.x * adj.d.x + m.o.x * adj.o.x + m.o.y * adj.o.y;
}

// m r.
fn block_mul(m: Block, r: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(
        m.d.x * r.x + m.o.x * r.y + m.o.y * r.z,
        m.o.x * r.x + m.d.y * r.y + m.o.z * r.z,
        m.o.y * r.x + m.o.z * r.y + m.d.z * r.z,
    );
}

// The inverse of m, zero where it is singular (cpu::solve::Block::inverse).
fn block_inverse(m: Block) -> Block {
    let adj = block_adjugate(m);
    let det = block_det(m, adj);
    var inv = Block(vec3<f32>(0.0), vec3<f32>(0.0));
    if det > 0.0 {
        let s = 1.0 / det;
        inv = Block(s * adj.d, s * adj.o);
    }
    return inv;
}
