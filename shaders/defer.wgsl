// The deferred list of a split fused kernel (plan::Kernel::Free): the free sweep over
// every particle appends the ids of those near a plane, and the fused kernel then runs over
// them alone, dispatched with their count. Layout (u32): the indirect dispatch arguments
// (x, y, z) at 0..3, the append counter at 3, the list's length at 4, the ids from 5. Which
// slot an id lands in depends on timing; what is computed for each particle does not.

fn defer(i: u32) {
    let slot = atomicAdd(&deferred[3], 1u);
    atomicStore(&deferred[5u + slot], i);
}

// One thread, between the sweep and the kernel over the list: its length into the dispatch
// arguments, folded as layout::dispatch::dispatch_groups folds, and the counter to zero.
@compute @workgroup_size(1)
fn defer_args() {
    let n = atomicExchange(&deferred[3], 0u);
    let groups = (n + WORKGROUP_SIZE - 1u) / WORKGROUP_SIZE;
    var x = groups;
    var y = 1u;
    if groups > 65535u {
        y = (groups + 65534u) / 65535u;
        x = (groups + y - 1u) / y;
    }
    atomicStore(&deferred[0], x);
    atomicStore(&deferred[1], y);
    atomicStore(&deferred[2], 1u);
    atomicStore(&deferred[4], n);
}
