# Sourced by scripts/build, scripts/test and scripts/lab: make a virtual environment with the course
# installed (once per change of pyproject.toml), then put it first on PATH.
#   COURSE_VENV   where (default .venv)
#   COURSE_EXTRA  which extra: dev (default: tests and instructor tools) or lab (students: JupyterLab only)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${COURSE_VENV:-$ROOT/.venv}"
EXTRA="${COURSE_EXTRA:-dev}"
PY="${PYTHON:-python3}"
stamp="$VENV/.course-installed"
want="$(cat "$ROOT/pyproject.toml" | sha256sum | cut -c1-16)-$EXTRA"
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  started=$SECONDS
  echo "setting up $VENV with the course and its [$EXTRA] extra (python: $($PY --version 2>&1)); about 3-5 minutes the first time" >&2
  echo "  [1/3] virtual environment" >&2
  "$PY" -m venv "$VENV"
  echo "  [2/3] pip" >&2
  "$VENV/bin/python" -m pip install --quiet --upgrade pip > "$VENV/pip.log" 2>&1 || { tail -20 "$VENV/pip.log" >&2; exit 1; }
  echo "  [3/3] the course and its dependencies (one line per package; full log: $VENV/pip.log)" >&2
  # pip's own lines, cut to one per package: progress without the noise (the full log is kept).
  if ! "$VENV/bin/python" -m pip install --progress-bar off -e "$ROOT[$EXTRA]" 2>&1 | tee -a "$VENV/pip.log" \
      | awk '/^Collecting /{ printf "        %s\n", $2; fflush() }' >&2; then
    echo "pip failed; the end of $VENV/pip.log:" >&2
    grep -v "^WARNING: Location" "$VENV/pip.log" | tail -20 >&2
    exit 1
  fi
  # No "Jupyter news" pop-up and no update check: there is no internet to ask, and they hide the page.
  mkdir -p "$VENV/share/jupyter/lab/settings"
  cat > "$VENV/share/jupyter/lab/settings/overrides.json" <<'EOF'
{"@jupyterlab/apputils-extension:notification": {"fetchNews": "false", "checkForUpdates": false}}
EOF
  echo "$want" > "$stamp"
  echo "set up in $((SECONDS - started)) s" >&2
fi
export PATH="$VENV/bin:$PATH"
cd "$ROOT"
