# A coordinator and N workers on a private network:
#
#   echo "$(head -c 24 /dev/urandom | base64)" > deploy/token
#   docker compose -f deploy/compose.yaml up --scale worker=4
#
# The study's database is on the coevo-data volume; `docker compose run --rm --entrypoint coevo
# coordinator export individuals --db /data/study.sqlite` exports it.
services:
  coordinator:
    image: coevo:latest
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    entrypoint: ["coevo"]
    command:
      - study
      - --preset
      - quick
      - --runs
      - "2"
      - --seed
      - "1"
      - --listen
      - 0.0.0.0:50051
      - --local-threads
      - "0"
      - --token-file
      - /run/secrets/coevo_token
      - --db
      - /data/study.sqlite
    volumes:
      - coevo-data:/data
    secrets:
      - coevo_token
    networks:
      - coevo
    healthcheck:
      disable: true
  worker:
    image: coevo:latest
    command:
      - --coordinator
      - http://coordinator:50051
      - --token-file
      - /run/secrets/coevo_token
      - --health-listen
      - 0.0.0.0:50052
      - --drain-timeout-secs
      - "60"
    secrets:
      - coevo_token
    networks:
      - coevo
    depends_on:
      coordinator:
        condition: service_started
    healthcheck:
      test: ["CMD", "coevo-worker", "--check-health", "127.0.0.1:50052"]
      interval: 5s
      timeout: 3s
      retries: 3
    # Longer than the drain timeout: a stopped worker finishes and reports its jobs.
    stop_grace_period: 90s
secrets:
  coevo_token:
    file: ./token
volumes:
  coevo-data: {}
networks:
  coevo: {}
