# hdfx: set-up, the sample render and the tests. Every target is idempotent.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.hdfx-installed
APT_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libglx-mesa0 libopengl0
# hdfx view (PySide6 wheels): the offscreen platform (tests) needs fontconfig, freetype,
# xkbcommon, glib, dbus and a font; the xcb platform (a desktop or Xvfb) the xcb libraries.
APT_PACKAGES += libfontconfig1 libfreetype6 libxkbcommon0 libglib2.0-0 libdbus-1-3 \
	fonts-dejavu-core libx11-6 libx11-xcb1 libxcb1 libxkbcommon-x11-0 libxcb-cursor0 \
	libxcb-icccm4 libxcb-image0 libxcb-keysyms1 libxcb-randr0 libxcb-render-util0 \
	libxcb-shape0 libxcb-shm0 libxcb-sync1 libxcb-xfixes0 libxcb-xkb1 libxcb-render0 \
	libxcb-util1
SHOT   := usd_scenes/sample_shot/sample_shot.usda

.PHONY: setup system-packages render test test-slow test-all lint clean

setup: system-packages $(STAMP)

# Mesa EGL + llvmpipe for headless GL; python3-venv where Debian splits it out.
system-packages:
	@missing=""; \
	for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	$(PYTHON) -c 'import venv, ensurepip' >/dev/null 2>&1 || missing="$$missing python3-venv"; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  else \
	    echo "missing system packages:$$missing (run as root: apt-get install$$missing)"; \
	  fi; \
	fi

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,viewer]' 'pytest-qt>=4.4'
	@touch $(STAMP)

render: setup
	$(BIN)/hdfx render $(SHOT) renders/sample_shot.####.png --frames 1:22 \
	    --renderSettingsPrimPath /Render/Settings --stats renders/sample_shot.stats.json

test: setup
	$(BIN)/python -m pytest -q

test-slow: setup
	$(BIN)/python -m pytest -q -m slow

test-all: setup
	$(BIN)/python -m pytest -q -m 'slow or not slow'

clean:
	rm -rf renders .pytest_cache
