//! The `armcal` command.
fn main() -> anyhow::Result<()> {
    Ok(())
}
