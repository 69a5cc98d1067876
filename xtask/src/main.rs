//! `cargo xtask`: workspace automation (reproduction suites come with issue 4).

fn main() -> anyhow::Result<()> {
    anyhow::bail!("no xtask command yet")
}
