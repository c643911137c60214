-- A job store as service/jobs/store.py made it before the migrations (commit 1b6c7d5), one finished job in it.
BEGIN TRANSACTION;
CREATE TABLE job_events (
	number INTEGER NOT NULL PRIMARY KEY AUTOINCREMENT, 
	job_id VARCHAR(32) NOT NULL, 
	status VARCHAR(16) NOT NULL, 
	stage VARCHAR(16) NOT NULL, 
	tasks_done INTEGER NOT NULL, 
	task_count INTEGER NOT NULL, 
	steps INTEGER NOT NULL, 
	progress FLOAT NOT NULL
);
INSERT INTO "job_events" VALUES(1,'18a298b8a32742d9925fe694d85c0e31','running','planning',0,0,0,0.0);
INSERT INTO "job_events" VALUES(2,'18a298b8a32742d9925fe694d85c0e31','succeeded','done',0,0,0,1.0);
CREATE TABLE jobs (
	id VARCHAR(32) NOT NULL, 
	status VARCHAR(16) NOT NULL, 
	created FLOAT NOT NULL, 
	started FLOAT, 
	finished FLOAT, 
	heartbeat FLOAT, 
	owner VARCHAR(128), 
	cancel_requested BOOLEAN NOT NULL, 
	stage VARCHAR(16) NOT NULL, 
	tasks_done INTEGER NOT NULL, 
	task_count INTEGER NOT NULL, 
	steps INTEGER NOT NULL, 
	progress FLOAT NOT NULL, 
	request BLOB NOT NULL, 
	result BLOB, 
	problem TEXT, 
	PRIMARY KEY (id)
);
INSERT INTO "jobs" VALUES('18a298b8a32742d9925fe694d85c0e31','succeeded',1.79815079543665146824e+09,1.79815079543826723102e+09,1.79815079544541406636e+09,1.79815079543826723102e+09,'vm:7450:05788c51',0,'done',0,0,0,1.0,X'789CAB56CACF4951B25230AC0500119F0307',X'78797A',NULL);
CREATE INDEX ix_jobs_status ON jobs (status);
CREATE INDEX ix_jobs_created ON jobs (created);
CREATE INDEX ix_job_events_job_id ON job_events (job_id);
DELETE FROM "sqlite_sequence";
INSERT INTO "sqlite_sequence" VALUES('job_events',2);
COMMIT;
