//! Integration tests of the core against the oracle and the goldens (one binary).
mod goldens;
mod properties;
mod vs_oracle;
