// Shared by the fuzz targets (included with `include!`, so each target stays one file).

/// The readers' memory budget under the fuzzer: what is resident now plus 256 MiB, so that
/// a claim the budget admits is decoded well within `-rss_limit_mb=2048 -timeout=2`, and a
/// larger one exercises the refusal.
#[allow(dead_code)]
fn fuzz_budget() -> bicluster::memory::MemoryBudget {
    bicluster::memory::MemoryBudget::flag(bicluster::memory::current_rss_bytes() + (256 << 20))
}
