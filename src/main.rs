#[global_allocator]
static ALLOC: bicluster::alloc::HugePageAlloc = bicluster::alloc::HugePageAlloc;

fn main() {
    bicluster::alloc::configure_malloc();
    std::process::exit(bicluster::cli::main());
}
