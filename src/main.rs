#[global_allocator]
static ALLOC: bicluster::alloc::HugePageAlloc = bicluster::alloc::HugePageAlloc;

fn main() {
    std::process::exit(bicluster::cli::main());
}
