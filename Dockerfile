# The image every ragno service in compose.yaml runs from (the router uses eclipse/zenoh).
FROM python:3.11-slim-bookworm

# Extra Debian packages, e.g. the AVR toolchain and simavr for the `hil` service.
ARG RAGNO_APT_EXTRA=""

ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MUJOCO_GL=egl

# Mesa EGL: MuJoCo renders the sim's camera offscreen on the CPU.
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libegl1 libegl-mesa0 libgl1-mesa-dri libglib2.0-0 ${RAGNO_APT_EXTRA} \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /app
# Pinned dependencies first, in their own layer: code changes do not reinstall them.
COPY requirements.txt ./
RUN pip install -r requirements.txt
# Extra Python packages, e.g. foxglove-sdk for the `foxglove` service (the extra ragno[foxglove]).
ARG RAGNO_PIP_EXTRA=""
RUN if [ -n "${RAGNO_PIP_EXTRA}" ]; then pip install ${RAGNO_PIP_EXTRA}; fi

COPY . .
# Editable, as `make dev` does: repo-relative files (schemas/, scenarios/) stay where the code
# expects them.
RUN pip install --no-deps -e .

# Not root; `dialout` gives the bridge the serial device passed with `devices:`.
RUN useradd --create-home --uid 1000 --groups dialout ragno \
 && mkdir -p /app/runs && chown ragno /app/runs
USER ragno

CMD ["ragno", "--help"]
