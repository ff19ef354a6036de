#[global_allocator]
static ALLOC: bicluster::alloc::HugePageAlloc = bicluster::alloc::HugePageAlloc;

fn main() {
    use bicluster::alloc::{configure_malloc, prepare_thread_heap, MAIN_THREAD_HEAP, WORKER_THREAD_HEAP};
    configure_malloc();
    prepare_thread_heap(MAIN_THREAD_HEAP);
    // The global pool (scene loading) with prepared heaps; if it cannot be set up here,
    // rayon starts its default one on first use.
    let _ = rayon::ThreadPoolBuilder::new().start_handler(|_| prepare_thread_heap(WORKER_THREAD_HEAP)).build_global();
    std::process::exit(bicluster::cli::main());
}
