# a list literal of large strings past the expression budget
mission: expr_list
root:
  check: "len(['a' * 9000, 'a' * 9000]) > battery"  # reads a name: a constant is refused
