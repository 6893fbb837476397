# A team setup: PostgreSQL, two ekonte servers (which share work and pushes through the database),
# a standalone worker, and an SMTP catcher whose web page shows the mail ekonte sends.
# Build the image from this repository's Dockerfile-less build: `cargo build --release` first, then
# the services run the binary from ./target/release.
services:
  db:
    image: postgres:15
    environment:
      POSTGRES_PASSWORD: ekonte
      POSTGRES_DB: ekonte
    ports: ["5432:5432"]
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "postgres"]
      interval: 2s
  mail:
    image: axllent/mailpit
    ports: ["8025:8025", "1025:1025"]
  server1: &server
    image: debian:bookworm-slim
    volumes: ["./target/release/ekonte:/usr/local/bin/ekonte:ro", "./web/dist:/web:ro"]
    command: ["ekonte", "serve", "--bind", "0.0.0.0:8080"]
    environment:
      EKONTE_DATABASE_URL: postgres://postgres:ekonte@db:5432/ekonte
      EKONTE_SMTP_URL: smtp://mail:1025
      EKONTE_WEB_DIR: /web
    ports: ["8080:8080"]
    depends_on:
      db: { condition: service_healthy }
  server2:
    <<: *server
    ports: ["8081:8080"]
  worker:
    <<: *server
    command: ["ekonte", "worker"]
    ports: []
