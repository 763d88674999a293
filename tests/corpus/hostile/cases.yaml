# The hostile corpus: mission files written as an attacker would (docs/security.md).
# mode validate: `eva validate FILE` must end within 10 s; mode run: `eva run FILE` on the
# embedded lockstep simulator within 30 s. Every case: the exit status given (1 or 2), no
# traceback, peak memory under 500 MB, nothing written outside the report folder, and for
# every run that starts (exit 1) a report with status FAILURE and the reason given.
# expect: text the output must hold (the budget or the refusal named).

subtree_fanout: {file: validate/subtree_fanout.yaml, mode: validate, exit: 2,
                 expect: "budget MAX_SUBTREE_EXPANSIONS"}
node_flood: {file: validate/node_flood.yaml, mode: validate, exit: 2,
             expect: "budget MAX_COMPILED_NODES"}
include_fanout: {file: include_fanout/inc00.yaml, mode: validate, exit: 2,
                 expect: "budget MAX_INCLUDE_EXPANSIONS"}
param_share: {file: validate/param_share.yaml, mode: validate, exit: 2,
              expect: "budget MAX_VALUE_ELEMENTS"}
value_bytes: {file: validate/value_bytes.yaml, mode: validate, exit: 2,
              expect: "budget MAX_VALUE_BYTES"}
diagnostics_flood: {file: validate/diagnostics_flood.yaml, mode: validate, exit: 2,
                    expect: "more problems not shown (budget MAX_DIAGNOSTICS"}
include_absolute: {file: validate/include_absolute.yaml, mode: validate, exit: 2,
                   expect: "cannot include '/etc/passwd': outside the mission folder"}
include_dotdot: {file: validate/include_dotdot.yaml, mode: validate, exit: 2,
                 expect: "outside the mission folder"}
include_proc: {file: validate/include_proc.yaml, mode: validate, exit: 2,
               expect: "cannot include '/proc/self/environ': outside the mission folder"}
include_missing_outside: {file: validate/include_missing_outside.yaml, mode: validate, exit: 2,
                          expect: "outside the mission folder"}
include_reserved: {file: validate/include_reserved.yaml, mode: validate, exit: 2,
                   expect: "variable 'comms_age' is a reserved name"}
reserved_names: {file: validate/reserved_names.yaml, mode: validate, exit: 2,
                 expect: "parameter 'battery' is a reserved name"}
terminal_escape_validate: {file: validate/terminal_escape.yaml, mode: validate, exit: 2,
                           expect: "unknown node '\\x1b[1A\\x1b[2Knavigate'"}

photo_escape: {file: run/photo_escape.yaml, mode: run, exit: 1, reason: "hostile case done",
               photo: true}
photo_nul: {file: run/photo_nul.yaml, mode: run, exit: 1, reason: "hostile case done",
            photo: true}
ref_target: {file: run/ref_target.yaml, mode: run, exit: 1, reason: invalid_argument,
             expect: "FAILURE (invalid_argument"}
ref_goal: {file: run/ref_goal.yaml, mode: run, exit: 1, reason: invalid_argument}
ref_waypoints: {file: run/ref_waypoints.yaml, mode: run, exit: 1, reason: invalid_argument}
set_doubling: {file: run/set_doubling.yaml, mode: run, exit: 1, reason: invalid_argument,
               journal: "budget MAX_VALUE_ELEMENTS"}
set_squaring: {file: run/set_squaring.yaml, mode: run, exit: 1, reason: invalid_argument,
               journal: "budget MAX_INT_BITS"}
capture_far: {file: run/capture_far.yaml, mode: run, exit: 1, reason: no_line_of_sight}
log_flood: {file: run/log_flood.yaml, mode: run, exit: 1, reason: budget_exceeded,
            journal: "budget MAX_JOURNAL_BYTES"}
expr_concat: {file: run/expr_concat.yaml, mode: run, exit: 1, reason: check_error,
              journal: "budget MAX_STRING_CHARS"}
expr_list: {file: run/expr_list.yaml, mode: run, exit: 1, reason: check_error,
            journal: "budget MAX_SEQUENCE_ITEMS"}
terminal_escape_run: {file: run/terminal_escape.yaml, mode: run, exit: 1,
                      reason: "\e[2K\rSUCCESS", expect: ": FAILURE (\\x1b[2K\\rSUCCESS)"}
param_bomb: {file: run/param_bomb.yaml, mode: run, exit: 2, param_bomb: 40,
             expect: "document too large after alias expansion (budget MAX_NODES)"}
shared_checks: {file: validate/shared_checks.yaml, mode: validate, exit: 2,
                expect: "unknown node 'not_a_node'"}
