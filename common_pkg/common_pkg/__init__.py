"""
What every package of the project shares, and nothing else.

- `contract`: the system contract's names (topics, frames, default scenario and band colour);
  code imports them instead of spelling them.
- `stamps`: integer nanoseconds <-> `builtin_interfaces/Time`, the one place for it.
- `params`: one parameter spec (description, range, choices, type coercion), pure.
- `node_kit`: declaring those specs on an rclpy node, the unknown-name warning, and the one
  `main()` runner in the Jazzy form that every node calls.
- `cli`: the one runner of every command-line tool (one line and exit 1 on a known error,
  130 on Ctrl-C, `--version`).
- `errors`: `ProjectError`, the base of every package's own error family.
"""
