# GlassRecon demo image: the same two commands as the README.
# Build: docker build -t glassrecon .   Run: docker run -p 8000:8000 glassrecon
FROM python:3.11-slim
RUN apt-get update && apt-get install -y --no-install-recommends libgl1 libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/glassrecon
COPY . .
# Bind to all interfaces inside the container so the published port reaches the app.
ENV GLASSRECON_HOST=0.0.0.0
EXPOSE 8000
CMD ["./scripts/demo"]
