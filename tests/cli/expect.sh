#!/usr/bin/env bash
# expect.sh EXIT_CODE REGEX -- COMMAND...: runs COMMAND, passes when it exits with EXIT_CODE and its combined
# stdout+stderr matches the extended REGEX. Used by the CLI tests of the real executables.
set -u
want_code=$1; regex=$2; shift 2
[ "$1" = "--" ] && shift
out=$("$@" 2>&1); code=$?
if [ "$code" != "$want_code" ]; then
  printf 'expected exit code %s, got %s\ncommand: %s\noutput:\n%s\n' "$want_code" "$code" "$*" "$out"; exit 1
fi
if ! grep -Eq -- "$regex" <<<"$out"; then
  printf 'output does not match /%s/\ncommand: %s\noutput:\n%s\n' "$regex" "$*" "$out"; exit 1
fi
echo "ok: exit $code, output matches /$regex/"
