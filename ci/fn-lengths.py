#!/usr/bin/env python3
"""Lines per Rust function (signature line to closing brace), longest first.

    ci/fn-lengths.py [--min N] FILE...
    ci/fn-lengths.py [--min N] --per-frame    # the files of the sidecar's per-frame path
    ci/fn-lengths.py --per-frame --max 80     # exit 1 naming every function longer than 80 lines

A brace counter that skips comments, strings and char literals: good enough for this
code base (no raw strings with braces on the per-frame path). `impl X` blocks name their
methods `X::name`; the bodies of `#[cfg(test)]` modules are left out. Used for the
function-length table in docs/architecture.md.
"""
import re
import sys

# What Pipeline::step and the robot-state update reach (docs/architecture.md, "Function
# lengths on the per-frame path"); their constructors and validators are in the same files.
PER_FRAME = [
    'crates/sidecar/src/pipeline.rs', 'crates/sidecar/src/predict.rs', 'crates/sidecar/src/predict/gate.rs', 'crates/sidecar/src/predict/resample.rs',
    'crates/sidecar/src/predict/kernels.rs', 'crates/sidecar/src/phase.rs', 'crates/sidecar/src/ensemble.rs', 'crates/sidecar/src/forecast.rs',
    'crates/sidecar/src/skeleton.rs', 'crates/sidecar/src/hazard.rs', 'crates/sidecar/src/robot.rs', 'crates/sidecar/src/shapes.rs', 'crates/sidecar/src/collision.rs',
    'crates/sidecar/src/geom.rs', 'crates/sidecar/src/ssm.rs', 'crates/sidecar/src/surprise.rs', 'crates/sidecar/src/wire.rs',
    # the run loop and its IPC: waiting, receiving, publishing, the observers of the publish step
    'crates/sidecar/src/run.rs', 'crates/sidecar/src/run/wake.rs', 'crates/sidecar/src/run/events.rs',
    'crates/sidecar/src/run/metrics.rs', 'crates/sidecar/src/ipc.rs',
]

FN = re.compile(r'^\s*(?:pub(?:\([^)]*\))?\s+)?(?:const\s+)?(?:unsafe\s+)?(?:extern\s+"C"\s+)?fn\s+(\w+)')
IMPL = re.compile(r'^\s*impl(?:<[^>]*>)?\s+(?:[\w:<>, ]+\s+for\s+)?([\w]+)')


def strip(line, state):
    """Returns the line's code without comments/strings; state carries block comments."""
    out = []
    i = 0
    n = len(line)
    while i < n:
        if state['block']:
            j = line.find('*/', i)
            if j < 0:
                return ''.join(out)
            state['block'] = False
            i = j + 2
            continue
        c = line[i]
        if line.startswith('//', i):
            break
        if line.startswith('/*', i):
            state['block'] = True
            i += 2
            continue
        if c == '"':
            i += 1
            while i < n and line[i] != '"':
                i += 2 if line[i] == '\\' else 1
            i += 1
            continue
        if c == "'":
            m = re.match(r"'(\\.|[^\\'])'", line[i:])
            if m:
                i += len(m.group(0))
                continue
        out.append(c)
        i += 1
    return ''.join(out)


def lengths(path):
    lines = open(path, encoding='utf-8').read().split('\n')
    state = {'block': False}
    depth = 0
    impl_stack = []  # (name, depth at which its body opened)
    open_fns = []  # (name, start line, depth at which its body opened)
    pending_impl = None
    pending_fn = None
    nest = 0  # ( and [ depth: a `;` inside `[f32; N]` does not end a declaration
    cfg_test = False  # the last attribute seen was #[cfg(test)]
    test_depth = None  # depth at which a #[cfg(test)] module's body opened
    pending_test = False
    result = []
    for no, raw in enumerate(lines, 1):
        code = strip(raw, state)
        if re.match(r'^\s*#\[cfg\(test\)\]', code):
            cfg_test = True
            continue
        if cfg_test and re.match(r'^\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+\w+\s*\{', code) and test_depth is None:
            pending_test = True
        if code.strip():
            cfg_test = False
        m = FN.match(code)
        if m and pending_fn is None:
            owner = impl_stack[-1][0] if impl_stack else None
            name = f'{owner}::{m.group(1)}' if owner and not open_fns else m.group(1)
            pending_fn = (name, no)
        m = IMPL.match(code)
        if m and pending_impl is None and not open_fns:
            pending_impl = m.group(1)
        for c in code:
            if c in '([':
                nest += 1
            elif c in ')]':
                nest -= 1
            elif c == '{':
                depth += 1
                if pending_test:
                    test_depth = depth
                    pending_test = False
                elif pending_fn is not None:
                    open_fns.append((pending_fn[0], pending_fn[1], depth))
                    pending_fn = None
                elif pending_impl is not None:
                    impl_stack.append((pending_impl, depth))
                    pending_impl = None
            elif c == '}':
                if open_fns and open_fns[-1][2] == depth:
                    name, start, _ = open_fns.pop()
                    if test_depth is None:
                        result.append((no - start + 1, name, start))
                if test_depth == depth:
                    test_depth = None
                if impl_stack and impl_stack[-1][1] == depth:
                    impl_stack.pop()
                depth -= 1
            elif c == ';' and nest == 0:
                # a declaration without a body (trait method, extern fn)
                if pending_fn is not None:
                    pending_fn = None
                if pending_impl is not None:
                    pending_impl = None
    return result


def main(argv):
    minimum = 0
    maximum = None
    rest = []
    i = 0
    while i < len(argv):
        if argv[i] in ('--min', '--max') and i + 1 < len(argv):
            if argv[i] == '--min':
                minimum = int(argv[i + 1])
            else:
                maximum = int(argv[i + 1])
            i += 2
        else:
            rest.append(argv[i])
            i += 1
    argv = rest
    if argv == ['--per-frame']:
        argv = PER_FRAME
    rows = []
    for path in argv:
        for n, name, start in lengths(path):
            if n >= minimum:
                rows.append((n, name, f'{path}:{start}'))
    rows.sort(key=lambda r: (-r[0], r[2]))
    if maximum is not None:
        over = [r for r in rows if r[0] > maximum]
        for n, name, where in over:
            print(f'{n:5}  {name:40}  {where}  (over {maximum} lines)')
        print(f'{len(rows)} functions, {len(over)} over {maximum} lines')
        return 1 if over else 0
    for n, name, where in rows:
        print(f'{n:5}  {name:40}  {where}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
