"""The paper's experiments: Table I and paper_table1."""
