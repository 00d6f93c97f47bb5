//! Integration tests of the core against the oracle (one binary).
mod properties;
mod vs_oracle;
