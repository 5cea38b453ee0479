// The 27-cell neighbour walk every pair kernel takes (cpu::grid's order): the cells around a
// particle's own in a fixed order (z, then y, then x slowest to fastest, each -1, 0, 1), each
// cell's slot's ids ascending, and of those only the other particles whose cell it is (a slot
// holds every cell that hashes to it). The interaction's force, sph's density and the
// roofline's gather all sum over this walk, in its order:
//
//     var walk = neighbours_of(i);
//     var j = 0u;
//     while next_neighbour(&walk, &j) { ... }

struct Neighbours {
    // The particle whose neighbours these are.
    i: u32,
    // Its cell.
    centre: vec3<i32>,
    // The next of the 27 cells to enter, 0..27.
    k: i32,
    // The cell being walked, and the range of its slot's ids still to visit.
    cell: vec3<i32>,
    m: u32,
    end: u32,
}

fn neighbours_of(i: u32) -> Neighbours {
    return Neighbours(i, grid_cells[i].xyz, 0, vec3<i32>(0), 0u, 0u);
}

// The walk's next neighbour into `j`; false once the 27 cells are done.
fn next_neighbour(w: ptr<function, Neighbours>, j: ptr<function, u32>) -> bool {
    loop {
        if (*w).m < (*w).end {
            let id = grid_ids[(*w).m];
            (*w).m += 1u;
            if id != (*w).i && all(grid_cells[id].xyz == (*w).cell) {
                *j = id;
                return true;
            }
        } else {
            if (*w).k >= 27 {
                break;
            }
            let k = (*w).k;
            (*w).cell = (*w).centre + vec3<i32>(k % 3 - 1, (k / 3) % 3 - 1, k / 9 - 1);
            let s = slot_of((*w).cell);
            (*w).m = grid_starts[s];
            (*w).end = grid_starts[s + 1u];
            (*w).k += 1;
        }
    }
    return false;
}
