# Broken mission files and the first diagnostic each must give: a message substring
# and its line:col. Checked by tests/test_language_corpus.py.

alias_bomb: {at: '5:36', message: "document too large"}
bad_enum: {at: '3:55', message: "'on_unreachable' must be one of skip, fail, got 'cry'"}
bad_ref_syntax: {at: '3:20', message: "'$1abc' is not a valid reference"}
bad_route: {at: '3:29', message: "'waypoints' must be a non-empty list of [x, y] or [x, y, yaw] points"}
binary_garbage: {at: '1:1', message: "not a text file"}
deep_nesting: {at: '2:206', message: "nesting too deep"}
duplicate_keys: {at: '2:1', message: "duplicate key 'mission'"}
empty: {at: '1:1', message: "empty mission file"}
empty_sequence: {at: '3:13', message: "'sequence' needs a non-empty list of child nodes"}
expr_call: {at: '3:11', message: "check: function '__import__' is not allowed"}
expr_dunder: {at: '3:11', message: "check: attribute '__class__' is not allowed"}
expr_eval: {at: '3:11', message: "check: function 'eval' is not allowed"}
expr_lambda: {at: '3:12', message: "check: lambda is not allowed"}
expr_syntax: {at: '3:20', message: "check: syntax error at column 10: unexpected end of expression"}
expr_unknown_name: {at: '3:11', message: "unknown name 'fuel' in expression"}
for_each_bad_as: {at: '3:30', message: "'for_each' as must be a variable name"}
guard_bad_expr: {at: '3:22', message: "guard condition: syntax error at column 10: unexpected end of expressi"}
guard_missing_do: {at: '3:5', message: "a guard needs 'when'"}
include_cycle: {at: '3:12', message: "include cycle: include_cycle.yaml -> include_cycle_b.yaml.txt -> inclu"}
include_missing: {at: '3:12', message: "cannot read included file 'no_such_file.yaml'"}
merge_key: {at: '4:3', message: "merge keys '<<' are not supported"}
missing_argument: {at: '3:13', message: "'navigate' needs argument 'goal'"}
missing_mission: {at: '1:1', message: "missing 'mission'"}
missing_root: {at: '1:1', message: "missing 'root'"}
node_not_mapping: {at: '4:7', message: "a node must be a mapping with exactly one key"}
not_a_mapping: {at: '1:1', message: "a mission file must be a mapping with 'mission' and 'root'"}
on_failure_bad: {at: '4:22', message: "'on_failure': 'then' must be one of skip, abort, ask_operator, got 'pr"}
out_of_range: {at: '3:39', message: "'tolerance' must be <= 2 m, got 9"}
parallel_bad_policy: {at: '3:22', message: "parallel policy must be 'all', 'one' or {n: N, failures: F}"}
param_bad_type: {at: '3:6', message: "parameter 'n': unknown type 'widget'"}
param_default_range: {at: '3:29', message: "default of parameter 'r' must be >= 0.3, got 0.1"}
retry_negative: {at: '3:18', message: "'retry': 'times' must be >= 0, got -2"}
sm_bad_initial: {at: '4:14', message: "initial state 'z' is not a state"}
sm_missing_do: {at: '6:10', message: "state 'a' needs 'do'"}
sm_missing_initial: {at: '4:5', message: "'state_machine' needs 'initial'"}
sm_unknown_outcome: {at: '6:35', message: "unknown outcome 'jammed' in state 'a': its node never sets it"}
sm_unknown_state: {at: '6:44', message: "unknown state 'b' in 'on' of state 'a'"}
sm_unreachable: {at: '7:7', message: "state 'b' is unreachable from initial state 'a'"}
subtree_bad_with: {at: '4:26', message: "'n' must be an integer, got 'many'"}
subtree_cycle: {at: '3:19', message: "subtree cycle: a -> a"}
tabs: {at: '3:1', message: "tab character in indentation; use spaces"}
tag: {at: '2:7', message: "tags are not allowed"}
teleop_not_bool: {at: '2:18', message: "'teleop_override' must be true or false"}
template_unclosed: {at: '3:15', message: "log message: unclosed '{' in template at column 7"}
timeout_ref: {at: '3:22', message: "'timeout' seconds must be a literal or a parameter"}
two_documents: {at: '3:1', message: "only one YAML document allowed"}
two_type_keys: {at: '3:3', message: "a node must have exactly one type key"}
undefined_ref: {at: '3:20', message: "'$nowhere' is not defined"}
unknown_argument: {at: '3:28', message: "'navigate' has no argument 'speed'"}
unknown_node: {at: '4:7', message: "unknown node 'fly_to' (kn"}
unknown_subtree: {at: '3:8', message: "unknown subtree 'nothing'"}
unknown_top_key: {at: '2:1', message: "unknown key 'weather' in mission file"}
wait_negative: {at: '3:9', message: "'wait': 'seconds' must be >= 0 s, got -1"}
with_without_use: {at: '2:21', message: "'with' only goes with 'use' or 'include'"}
wrong_type: {at: '3:39', message: "'tolerance' must be a number, got 'wide'"}
yaml_syntax: {at: '4:1', message: "YAML syntax error: expected the node content, but found '<stream end>'"}
