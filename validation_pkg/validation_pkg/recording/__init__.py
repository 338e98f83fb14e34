"""Recording: the bag writer thread behind a bounded queue, and the recorder node."""
