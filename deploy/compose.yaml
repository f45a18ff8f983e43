# A coordinator and N workers on a private network (docker compose or docker-compose >= 1.27):
#
#   deploy/build-images.sh                       # the image coevo:latest, no registry needed
#   head -c 24 /dev/urandom | base64 > deploy/token
#   docker-compose -f deploy/compose.yaml up --scale worker=4
#
# The coordinator runs a study (COEVO_PRESET, COEVO_RUNS, COEVO_SEED; default: quick, 2, 1)
# with its database on the coevo-data volume; restarted, it resumes the study from it. Workers
# start once the coordinator's health service answers. Export the results with
#   docker-compose -f deploy/compose.yaml run --rm --entrypoint coevo coordinator \
#     export individuals --db /data/study.sqlite
services:
  coordinator:
    image: ${COEVO_IMAGE:-coevo:latest}
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    entrypoint: ["/bin/sh", "-c"]
    command:
      - |
        if [ -s /data/study.sqlite ]; then
          exec coevo study --resume --db /data/study.sqlite --listen 0.0.0.0:50051 \
            --local-threads 0 --token-file /run/secrets/coevo_token --drain-timeout-secs 60 \
            --linger-secs "$${COEVO_LINGER_SECS}"
        else
          exec coevo study --preset "$${COEVO_PRESET}" --runs "$${COEVO_RUNS}" \
            --seed "$${COEVO_SEED}" --db /data/study.sqlite --listen 0.0.0.0:50051 \
            --local-threads 0 --token-file /run/secrets/coevo_token --drain-timeout-secs 60 \
            --linger-secs "$${COEVO_LINGER_SECS}"
        fi
    # SIGTERM (docker stop) drains: longer than --drain-timeout-secs.
    stop_grace_period: 90s
    environment:
      COEVO_PRESET: ${COEVO_PRESET:-quick}
      COEVO_RUNS: ${COEVO_RUNS:-2}
      COEVO_SEED: ${COEVO_SEED:-1}
      # Once the study is complete: how long to wait for workers that may not have heard it.
      COEVO_LINGER_SECS: ${COEVO_LINGER_SECS:-120}
      RUST_LOG: ${RUST_LOG:-info}
    volumes:
      - coevo-data:/data
    secrets:
      - coevo_token
    networks:
      - coevo
    healthcheck:
      # The coordinator's gRPC health service, probed with the worker binary's client.
      test: ["CMD", "coevo-worker", "--check-health", "127.0.0.1:50051"]
      interval: 2s
      timeout: 3s
      retries: 15
  worker:
    image: ${COEVO_IMAGE:-coevo:latest}
    command:
      - --coordinator
      - http://coordinator:50051
      - --token-file
      - /run/secrets/coevo_token
      - --health-listen
      - 0.0.0.0:50052
      - --drain-timeout-secs
      - "60"
    environment:
      RUST_LOG: ${RUST_LOG:-info}
    secrets:
      - coevo_token
    networks:
      - coevo
    depends_on:
      coordinator:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "coevo-worker", "--check-health", "127.0.0.1:50052"]
      interval: 5s
      timeout: 3s
      retries: 3
    # Longer than the drain timeout: a stopped worker finishes and reports its jobs.
    stop_grace_period: 90s
secrets:
  coevo_token:
    file: ${COEVO_TOKEN_FILE:-./token}
volumes:
  coevo-data: {}
networks:
  coevo: {}
