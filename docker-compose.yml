# Production-like deployment: PostgreSQL, Redis, migrations once, web replicas (gunicorn) behind
# one nginx proxy, and Celery workers.
#   DJANGO_SECRET_KEY=... DJANGO_ALLOWED_HOSTS=study.example.org docker compose up -d
# DJANGO_SECRET_KEY has no default: compose refuses to start without it.
services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_DB: kinopsis
      POSTGRES_USER: kinopsis
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-kinopsis}
    volumes: [pgdata:/var/lib/postgresql/data]
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U kinopsis -d kinopsis"]
      interval: 5s
      timeout: 5s
      retries: 10

  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes"]
    volumes: [redisdata:/data]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 5s
      retries: 10

  # Migrations run once, before any web or worker replica starts (replicas would race).
  migrate:
    build: .
    environment: &app-env
      DJANGO_SETTINGS_MODULE: webapp.settings.production
      DJANGO_SECRET_KEY: ${DJANGO_SECRET_KEY:?set DJANGO_SECRET_KEY}
      DJANGO_ALLOWED_HOSTS: ${DJANGO_ALLOWED_HOSTS:-localhost}
      DJANGO_CSRF_TRUSTED_ORIGINS: ${DJANGO_CSRF_TRUSTED_ORIGINS:-}
      DJANGO_SECURE_SSL_REDIRECT: ${DJANGO_SECURE_SSL_REDIRECT:-1}
      DATABASE_URL: postgres://kinopsis:${POSTGRES_PASSWORD:-kinopsis}@postgres:5432/kinopsis
      CELERY_BROKER_URL: redis://redis:6379/0
      # Behind the proxy below: its X-Forwarded-For is the participant's address.
      KINOPSIS_PROXY_HOPS: ${KINOPSIS_PROXY_HOPS:-1}
      # Media live in the "media" volume, which the proxy sends itself (X-Accel-Redirect), so
      # no web worker is held by a clip download; or, with deploy/s3.env (see
      # deploy/s3.env.example: KINOPSIS_MEDIA_BUCKET and boto3's settings), in an S3 bucket
      # every machine reaches. A value set here would override that file's: none is.
      KINOPSIS_MEDIA_ACCEL_REDIRECT: ${KINOPSIS_MEDIA_ACCEL_REDIRECT:-/protected-media/}
    env_file: &s3-env [{path: ./deploy/s3.env, required: false}]
    command: python manage.py migrate --noinput
    restart: "no"
    depends_on:
      postgres: {condition: service_healthy}

  # Stateless web replicas: `docker compose up -d --scale web=2`. No host port of their own;
  # the proxy spreads requests over them. The image's CMD serves ASGI workers (uvicorn) that
  # slow clients cannot starve; static files are collected into the image at build time.
  web:
    build: .
    environment: *app-env
    env_file: *s3-env
    volumes: [media:/data/media]
    depends_on:
      migrate: {condition: service_completed_successfully}
      redis: {condition: service_healthy}
    healthcheck:
      # /healthz queries the database: a replica that cannot reach it leaves the rotation.
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz')"]
      interval: 10s
      timeout: 5s
      retries: 5

  proxy:
    image: nginx:1.27
    # The media volume, read-only, for the internal /protected-media/ location.
    volumes: ["./deploy/nginx.conf:/etc/nginx/conf.d/default.conf:ro", "media:/data/media:ro"]
    ports: ["8000:8080"]
    depends_on:
      web: {condition: service_healthy}

  worker:
    build: .
    environment: *app-env
    env_file: *s3-env
    command: celery -A webapp worker -Q default,synthesis --loglevel=INFO --concurrency=2
    volumes: [media:/data/media]
    depends_on:
      migrate: {condition: service_completed_successfully}
      redis: {condition: service_healthy}
    healthcheck:
      test: ["CMD-SHELL", "celery -A webapp inspect ping -d celery@$$HOSTNAME"]
      interval: 30s
      timeout: 10s
      retries: 3

  # The one scheduler of periodic work (re-sending what waited for the broker). Workers run
  # without --beat; a lease in the database keeps a second scheduler from running the work
  # twice, so scaling this (or a worker started with --beat) is harmless, merely useless.
  beat:
    build: .
    environment: *app-env
    env_file: *s3-env
    command: celery -A webapp beat --loglevel=INFO
    depends_on:
      migrate: {condition: service_completed_successfully}
      redis: {condition: service_healthy}

volumes:
  pgdata:
  redisdata:
  media:
