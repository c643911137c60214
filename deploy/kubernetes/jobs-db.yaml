# The jobs' store every Tandem pod shares (TANDEM_JOBS_DB): a SQLAlchemy URL. As given, the
# PostgreSQL of postgres.yaml; set the same password in both Secrets before applying (special
# characters percent-encoded here). For a managed PostgreSQL instead, put its URL here
# (postgresql+psycopg://user:password@host:5432/db?sslmode=require) and do not apply
# postgres.yaml. The service creates and migrates its tables at start.
apiVersion: v1
kind: Secret
metadata:
  name: tandem-jobs-db
  labels: {app.kubernetes.io/name: tandem}
type: Opaque
stringData:
  url: postgresql+psycopg://tandem:change-me@tandem-postgres:5432/tandem
