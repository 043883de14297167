# teachlab: the study server in a small image.
#
#   docker build -t teachlab .
#   docker run -d -p 8000:8000 -v teachlab-data:/data teachlab
#   docker logs <container>     # the experimenter's sign-in link, printed at the first start
#
# The SQLite database (and the generated admin token beside it) lives on the /data volume;
# set TEACHLAB_DATABASE_URL=postgresql+psycopg://... to use PostgreSQL instead. The server
# migrates the database at every start, then serves on port 8000.

FROM python:3.11-slim AS build
# uv.lock fixes every package at the version that passed the suite, each file hash-checked:
# uv, itself at the lock's version and hashes, installs them into /opt/venv.
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    UV_PROJECT_ENVIRONMENT=/opt/venv UV_PYTHON_DOWNLOADS=never UV_LINK_MODE=copy UV_NO_CACHE=1
# The source folder is the app's home: static/, templates/ and migrations/ are found beside
# app/ as in a checkout, so the project is installed in place (editable) from here.
WORKDIR /srv/teachlab
COPY pyproject.toml uv.lock README.md alembic.ini ./
COPY scripts/locked_requirement.py ./scripts/
RUN python scripts/locked_requirement.py uv > /tmp/uv-requirement.txt \
    && pip install --no-cache-dir --require-hashes -r /tmp/uv-requirement.txt
RUN python -m venv /opt/venv
# The dependencies first, in a layer of their own that a change of the code leaves as it is.
RUN uv sync --locked --no-install-project --extra postgres
COPY app ./app
COPY static ./static
COPY templates ./templates
COPY migrations ./migrations
COPY studies ./studies
RUN uv sync --locked --extra postgres

FROM python:3.11-slim
# Only the virtualenv and the source folder come over: no compiler, no pip cache.
COPY --from=build /opt/venv /opt/venv
COPY --from=build /srv/teachlab /srv/teachlab
RUN useradd --system --uid 10001 --no-create-home --home-dir /nonexistent teachlab \
    && mkdir -p /data \
    && chown teachlab:teachlab /data
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    MPLCONFIGDIR=/tmp/matplotlib \
    TEACHLAB_DATABASE_URL=sqlite:////data/teachlab.db \
    TEACHLAB_PORT=8000
WORKDIR /srv/teachlab
VOLUME /data
USER teachlab
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD python -c "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/healthz' % os.environ.get('TEACHLAB_PORT', '8000'), timeout=4)"
CMD ["teachlab", "serve", "--host", "0.0.0.0"]
