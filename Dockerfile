FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 DJANGO_SETTINGS_MODULE=webapp.settings.production
RUN apt-get update && apt-get install -y --no-install-recommends libgl1 libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md ./
COPY webapp webapp
COPY studies studies
COPY synthesis synthesis
COPY analysis analysis
COPY manage.py ./
RUN pip install --no-cache-dir . && useradd --create-home kinopsis \
    && mkdir -p /data/media /data/static && chown -R kinopsis /data
ENV KINOPSIS_MEDIA_ROOT=/data/media KINOPSIS_STATIC_ROOT=/data/static KINOPSIS_VAR_DIR=/data
USER kinopsis
EXPOSE 8000
CMD ["gunicorn", "webapp.wsgi", "--bind", "0.0.0.0:8000", "--workers", "4", "--timeout", "60"]
