openapi: 3.1.0
info:
  title: chango
  version: 0.1.0
  summary: Day-of-launch Chi Table design for the SLS boost stage.
  description: |
    The DOLILU service. The day-of-launch console posts each balloon
    release as a design; a worker pool designs the Chi Table (docs/MODEL.md
    §6–7) on the prepared environment (§11) and stores it as the launch's
    next version. Versions are numbered 1, 2, 3, … per launch in the order
    designs finish and are never changed. Monte Carlo sets (docs/MODEL.md §13.2) run on
    the same workers in chunks of cases, always after the designs waiting.

    Errors are always `{"error": {"code", "message", "field"?}}`; `field`
    is the dotted path of the request field at fault. Write routes (POST,
    DELETE) need a bearer token with the `designer` role, read routes a
    `reader` or `designer` token. With no tokens configured there is no
    auth and the service listens on loopback only; then the `Host` must be
    `localhost`, a loopback address or the listen address (else 403
    `host_not_allowed`), and a write whose `Origin` is not this origin is
    403 `origin_not_allowed`. `/healthz`, `/readyz` and `/metrics` are open.
    A body that must be a JSON object and is another kind of JSON is 422
    with `field: "body"`. Failed bearer tokens and logins are counted per
    client address: after 5, the address is blocked for 1 s, doubling with
    each further failure up to 60 s, answered 429 `too_many_failures` with
    `Retry-After`. An unknown route's 404 names the nearest route; a
    browser (`Accept: text/html`) gets its 404s as an HTML page. JSON
    bodies end with a newline. HTML and SVG answers carry
    `X-Frame-Options: DENY` and a Content-Security-Policy allowing only
    their own inline script and style; every answer `X-Content-Type-Options:
    nosniff`.

    Connections: at most `max_connections` (512) are served at once. Past
    the cap a small reserve (`connection_reserve`, 16) answers `/healthz`,
    `/readyz` and `/metrics` as usual and every other route with 503
    `too_many_connections` + `Retry-After: 1`, one request per connection;
    past the reserve a connection is closed as soon as it is accepted. A
    request head must be complete within `header_read_timeout_s` (10 s) of
    the connection opening or of its first byte, and a connection with no
    request in progress and no traffic for `idle_timeout_s` (75 s) is
    closed, whether kept alive between requests or owing a head (so an
    idle timeout shorter than the header timeout holds too).

    Store faults: when the store cannot do what a request needs (files
    unwritable, disk full, PostgreSQL or the database gone, or back without
    its tables) any route answers 503 `store_unavailable` with
    `Retry-After: 5`, a message naming the backend, and nothing stored; a
    500 is a bug. The service repairs its store connections and re-runs
    migrations itself once the fault clears.

    Compression: every response is sent gzip- or br-encoded when
    `Accept-Encoding` allows (br on a tie), with `Vary: accept-encoding`.
    Responses with an ETag (versions, their views, plots) have one strong
    ETag per coding: the identity body's (its SHA-256 for versions and
    version plots) with `-gzip` or `-br` inside the quotes. `If-None-Match`
    (weak comparison, `*` allowed) with the ETag of the coding the request
    negotiates answers 304.
servers:
  - url: http://127.0.0.1:8080
security:
  - bearer: []
tags:
  - name: health
  - name: missions
  - name: designs
  - name: chi-tables
  - name: plots
  - name: montecarlo
  - name: board
  - name: operations

paths:
  /healthz:
    get:
      tags: [health]
      summary: The process is alive.
      security: []
      responses:
        "200":
          description: Alive.
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: { type: string, const: ok }
  /readyz:
    get:
      tags: [health]
      summary: The store takes a write and has this binary's schema, every worker running, missions loaded.
      description: |
        The store check upserts this replica's probe row (at most every 2 s;
        a fresher call gets the last answer, `probe_age_s` old) and compares
        the applied migration with this binary's. Not ready, the body's
        `reason` says why (every problem, joined). At start, while the store
        cannot be used (a full disk, an unwritable file, PostgreSQL not up),
        the service waits and tries again (1 s, doubling to 10 s, each try
        logged with its reason) instead of exiting: `/readyz` answers 503
        with `status: starting`, the store's `reason`, `store_attempts` and
        `retry_in_s`; `/healthz` answers 200; every other route 503
        `starting` with `Retry-After`.
      security: []
      responses:
        "200":
          description: Ready.
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: { type: string, const: ready }
                  replica: { type: string, description: This replica's id (CHANGO_REPLICA_ID). }
                  database:
                    type: object
                    properties:
                      backend: { type: string, enum: [sqlite, postgresql] }
                      ok: { type: boolean }
                      writes: { type: boolean, description: The probe write went through. }
                      schema_version: { type: [integer, "null"], description: The highest migration applied. }
                      schema_expected: { type: integer, description: The migration this binary needs. }
                      probe_ms: { type: number, description: Time the probe took. }
                      probe_age_s: { type: number, description: Age of this answer (probes are rate-limited). }
                  workers: { type: integer }
                  workers_alive: { type: integer }
                  missions: { type: integer }
                  queue_depth: { type: integer }
        "503":
          $ref: "#/components/responses/NotReady"
  /metrics:
    get:
      tags: [health]
      summary: Prometheus text exposition.
      description: |
        `chango_jobs{state}` (the shared database, the same on every
        replica); labelled `replica`: `chango_replica_info{backend}`,
        `chango_store_size_bytes{backend}`, `chango_store_rows{table}` (left out while the store is down, when `chango_store_up{replica,backend}` is 0); `chango_auth_failures_total{replica,kind}`, `chango_auth_throttled_total{replica}`; `chango_queue_depth`, `chango_workers`, `chango_workers_busy`,
        `chango_jobs_finished_total{outcome}`,
        `chango_design_duration_seconds` and `chango_design_iterations`
        (histograms), `chango_http_request_duration_seconds{method,route,status}`,
        `chango_http_connections_open{pool}` (`main`, `reserve`),
        `chango_http_connection_events_total{event}` (`accepted`,
        `reserve`, `refused`, `header_timeout`, `idle_timeout`, `busy`);
        Monte Carlo: `chango_montecarlo_sets{state}` (the shared database),
        `chango_montecarlo_cases_total` (outcomes this replica stored) and
        `chango_montecarlo_chunks_total{outcome}` (done, released to a
        design or at shutdown, lost, cancelled, failed).
      security: []
      responses:
        "200":
          description: Metrics.
          content:
            text/plain:
              schema: { type: string }

  /v1/backup:
    post:
      tags: [operations]
      summary: A consistent copy of the service's SQLite database, taken while it runs (designer token).
      description: |
        `VACUUM INTO` a new file in the service's temporary folder (one read
        transaction: designs and reads wait for it), read back, deleted and
        sent whole, its SHA-256 in `X-Chango-Backup-Sha256`. `chango backup
        PATH` calls this while `chango serve` holds the file (SQLite files
        are held in exclusive locking mode, so no other process can read
        them) and writes PATH only once the copy is complete and its hash
        checked. A PostgreSQL store answers 409 `backup_by_pg_dump` with the
        `pg_dump` line to run.
      responses:
        "200":
          description: The SQLite database file.
          headers:
            X-Chango-Backup-Sha256: { schema: { type: string }, description: "SHA-256 of the body (lower-case hex)." }
          content:
            application/vnd.sqlite3:
              schema: { type: string, format: binary }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409":
          description: The store is PostgreSQL (code `backup_by_pg_dump`); the message is the pg_dump line.
          content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
        "413": { $ref: "#/components/responses/TooLarge" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503":
          description: The copy could not be written (code `backup_failed`, e.g. the temporary folder is full) or the store is down; retry after `Retry-After` seconds.
          headers:
            Retry-After: { schema: { type: integer } }
          content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
  /v1/missions:
    get:
      tags: [missions]
      summary: The configured missions (the embedded reference and the mission directory's files).
      responses:
        "200":
          description: Missions.
          content:
            application/json:
              schema:
                type: object
                properties:
                  missions:
                    type: array
                    items:
                      type: object
                      properties:
                        id: { type: string }
                        description: { type: string }
                        vehicle: { type: string }
                        launch_site: { type: object }
                        source: { type: string, description: "`embedded` or the file path" }
                        url: { type: string }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/missions/{mission}:
    get:
      tags: [missions]
      summary: One mission's vehicle and mission data (the mission data file shape).
      parameters:
        - { name: mission, in: path, required: true, schema: { type: string } }
      responses:
        "200":
          description: The mission.
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: { type: string }
                  source: { type: string }
                  data: { type: object, description: "id, description, default_pmbt_f_by_month, vehicle, mission (docs/MODEL.md §12)" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /v1/launches/{launch}/designs:
    post:
      tags: [designs]
      summary: Design a Chi Table for a balloon release or a wind profiler scan.
      description: |
        Checks the body, prepares the environment and the case, stores a
        queued job and answers 202. Posting the same (launch, balloon id)
        again answers 200 with the existing job, whatever its state, so a
        console retry never makes a second version. Nothing is stored for
        a refused post.

        A wind profiler's scan (KSC's Doppler radar wind profiler: winds to
        about 18 km every 5 minutes, no pressure or temperature) is posted
        the same way, with a profile that gives winds only and
        `balloon.id` / `balloon.release_time` set to the scan's id and
        time (each scan its own id, so each becomes its own version). Its
        atmosphere comes from the balloon version `atmosphere_from` names,
        by default the launch's latest (a profiler version stands for the
        balloon version it used); the environment is that version's
        atmosphere, the profiler's winds over its range and the balloon's
        outside it, joined over the mission's band (docs/MODEL.md §11,
        chango's choices: the wind profiler). The job's and version's
        provenance record both sources (`winds_from`, `atmosphere_from`:
        version, balloon id, release time, Chi Table and environment
        SHA-256). Refused 422: a winds-only profile on a launch with no
        version (field `atmosphere_from`), `atmosphere_from` naming a
        version the launch does not have (`atmosphere_from.version`) or one
        of another mission, `atmosphere_from` with a profile that gives
        pressure or temperature, and profiler winds that fail the shear
        check, by themselves or where they join the balloon's.
      parameters:
        - $ref: "#/components/parameters/Launch"
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/DesignRequest" }
      responses:
        "202":
          description: Accepted; the job is queued.
          headers:
            Location: { schema: { type: string }, description: The job URL. }
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Job" }
        "200":
          description: This balloon was posted before; its job.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Job" }
        "400": { $ref: "#/components/responses/BadJson" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/LaunchQueueFull" }
        "503": { $ref: "#/components/responses/QueueFull" }
  /v1/launches/{launch}/jobs:
    get:
      tags: [designs]
      summary: A launch's jobs, newest first.
      parameters:
        - $ref: "#/components/parameters/Launch"
      responses:
        "200":
          description: Jobs.
          content:
            application/json:
              schema:
                type: object
                properties:
                  launch: { type: string }
                  jobs: { type: array, items: { $ref: "#/components/schemas/Job" } }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/jobs/{id}:
    get:
      tags: [designs]
      summary: A job's state, with the current Powell iteration and cost while running.
      parameters:
        - $ref: "#/components/parameters/JobId"
      responses:
        "200":
          description: The job.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Job" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
    delete:
      tags: [designs]
      summary: Cancel a queued or running job.
      description: |
        The job becomes `cancelled` at once; a running design stops at its
        next Powell iteration and stores nothing.
      parameters:
        - $ref: "#/components/parameters/JobId"
      responses:
        "200":
          description: Cancelled.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Job" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /v1/launches/{launch}/chi-tables:
    get:
      tags: [chi-tables]
      summary: A launch's Chi Table versions, newest first.
      parameters:
        - $ref: "#/components/parameters/Launch"
      responses:
        "200":
          description: Versions.
          content:
            application/json:
              schema:
                type: object
                properties:
                  launch: { type: string }
                  versions: { type: array, items: { $ref: "#/components/schemas/VersionSummary" } }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/chi-tables/{version}:
    get:
      tags: [chi-tables]
      summary: One version in full or light, or its flight table CSV.
      description: |
        JSON, `?view=full` (the default): the design result (docs/MODEL.md §12),
        the prepared environment it was designed on, the request (with the
        measured profile as posted) and the provenance. `?view=light` (for
        6-DOF and other downstream consumers): the same without `request`
        and `environment`, which `…/environment` holds; a few kB whatever
        the profile's size (README gives typical sizes). With
        `Accept: text/csv` or `?format=csv`: the flight table CSV, whose
        SHA-256 is the listed `chi_table_sha256` (also in the
        `X-Chi-Table-Sha256` header and its identity ETag).
      parameters:
        - $ref: "#/components/parameters/Launch"
        - $ref: "#/components/parameters/Version"
        - { name: format, in: query, required: false, schema: { type: string, enum: [json, csv] } }
        - { name: view, in: query, required: false, schema: { type: string, enum: [full, light], default: full }, description: "The JSON view (the CSV is the table whatever the view)." }
        - $ref: "#/components/parameters/AcceptEncoding"
        - { name: If-None-Match, in: header, required: false, schema: { type: string }, description: "The ETag of a copy held; 304 when it is current." }
      responses:
        "304":
          description: The copy held (its ETag in If-None-Match) is current.
        "200":
          description: The version.
          headers:
            ETag: { schema: { type: string }, description: "Per representation and coding: the SHA-256 of the identity body (for the CSV, the table's SHA-256), with `-gzip` or `-br` for those codings." }
            X-Chi-Table-Sha256: { schema: { type: string } }
            Content-Encoding: { schema: { type: string, enum: [gzip, br] } }
          content:
            application/json:
              schema:
                description: "The full view (Version) or, with `?view=light`, the light one (VersionLight); a full body also fits the light schema, so anyOf."
                anyOf:
                  - { $ref: "#/components/schemas/Version" }
                  - { $ref: "#/components/schemas/VersionLight" }
            text/csv:
              schema: { type: string, description: "delta_altitude_ft,roll_deg,pitch_deg,yaw_deg,throttle_pct" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/chi-tables/{version}/environment:
    get:
      tags: [chi-tables]
      summary: What a version was designed on, the request as posted (its measured profile) and the prepared environment.
      description: |
        The part of the full view the light view leaves out; megabytes for
        a version designed from a large profile. Immutable, with an ETag
        per coding like the version.
      parameters:
        - $ref: "#/components/parameters/Launch"
        - $ref: "#/components/parameters/Version"
        - $ref: "#/components/parameters/AcceptEncoding"
        - { name: If-None-Match, in: header, required: false, schema: { type: string }, description: "The ETag of a copy held; 304 when it is current." }
      responses:
        "304":
          description: The copy held (its ETag in If-None-Match) is current.
        "200":
          description: The request and environment of the version.
          headers:
            ETag: { schema: { type: string } }
            X-Chi-Table-Sha256: { schema: { type: string } }
          content:
            application/json:
              schema: { $ref: "#/components/schemas/VersionEnvironment" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/chi-tables/{version}/adjusted:
    get:
      tags: [chi-tables]
      summary: The table with the launch-slip yaw bias and/or the engine-out I-Loads applied (docs/MODEL.md §8–9).
      description: Computed on request; the stored version is never changed.
      parameters:
        - $ref: "#/components/parameters/Launch"
        - $ref: "#/components/parameters/Version"
        - { name: launch_slip_min, in: query, required: false, schema: { type: number }, description: "Launch slip [min] after the reference time, inside the mission's yaw-bias table." }
        - { name: engine_out_s, in: query, required: false, schema: { type: number }, description: "Engine-out time since liftoff [s]: the table as the flight software holds it after the engine out (modified at the dh of the flight of the — slip-adjusted — table at that time). Flying it from liftoff is not the engine-out flight (docs/MODEL.md §9)." }
        - { name: fit, in: query, required: false, schema: { type: string, format: uuid }, description: "With engine_out_s: (c1, c2) from this succeeded engine-out fit of the same launch (any of its versions) instead of the mission's. 404 for an unknown fit; 422 (field `fit`) for a fit of another launch, one not succeeded, or without engine_out_s." }
        - { name: format, in: query, required: false, schema: { type: string, enum: [json, csv] } }
      responses:
        "200":
          description: The adjusted table.
          content:
            application/json:
              schema:
                type: object
                properties:
                  launch: { type: string }
                  version: { type: integer }
                  original_chi_table_sha256: { type: string }
                  adjustments:
                    type: object
                    properties:
                      launch_slip_min: { type: [number, "null"] }
                      engine_out_s: { type: [number, "null"] }
                      engine_out_delta_altitude_ft: { type: [number, "null"] }
                      engine_out_coefficients: { type: [object, "null"], description: "{c1_deg_per_ft, c2_deg_per_ft2} applied." }
                      engine_out_coefficients_source: { type: [string, "null"], enum: [mission, fit, null] }
                      engine_out_fit: { type: [object, "null"], description: "With fit=ID: {id, url, version, chi_table_sha256} of the fit used." }
                  chi_table_sha256: { type: string }
                  chi_table: { type: array, items: { $ref: "#/components/schemas/ChiRow" } }
            text/csv:
              schema: { type: string }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/chi-tables/{version}/assessments:
    post:
      tags: [chi-tables]
      summary: Fly a version against a newer balloon profile (docs/MODEL.md §10).
      description: |
        Same body as a design (a wind profiler's winds too, on the
        atmosphere of the balloon version `atmosphere_from` names, by
        default the launch's latest). Answers the peaks of alpha, beta,
        alpha_t, q and q·alpha_t with their times, the separation state and
        its errors against the targets, and the flight's `load_verdict`
        against the mission's load limits (GO / NO-GO). The assessment is
        stored (kind `posted`, never changed; without the history) and its
        `id` and `url` answered; a store fault is a 503 and nothing is
        answered.
      parameters:
        - $ref: "#/components/parameters/Launch"
        - $ref: "#/components/parameters/Version"
        - { name: history, in: query, required: false, schema: { type: boolean, default: false }, description: Include the histories at every step boundary. }
        - { name: engine_out_s, in: query, required: false, schema: { type: number }, description: "Fly the engine-out flight (docs/MODEL.md §9): one core engine lost at this time since liftoff [s]; the table up to it, the table modified at the flight's dh there after it. The answer's `engine_out` says what was flown. Both flights of the plot have the engine out." }
        - { name: fit, in: query, required: false, schema: { type: string, format: uuid }, description: "With engine_out_s: (c1, c2) of this succeeded engine-out fit of the launch instead of the mission's (404 unknown; 422 field `fit` for another launch's, an unfinished one, or without engine_out_s)." }
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/DesignRequest" }
      responses:
        "200":
          description: The assessment.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Assessment" }
        "400": { $ref: "#/components/responses/BadJson" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "422": { $ref: "#/components/responses/Invalid" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/chi-tables/selected:
    get:
      tags: [board]
      summary: The table that will fly, for the 6-DOF consumer.
      description: |
        The launch's selected version (its latest selection, or its latest
        version while none has been made), exactly as
        `…/chi-tables/{version}` answers it: the JSON views (`?view=light`)
        or the flight table CSV (`Accept: text/csv`, `?format=csv`), with
        the same ETags. `X-Chi-Table-Version` names the version and
        `X-Chi-Table-Selection` why it is that one (`selection N` or
        `latest (none selected)`); `Cache-Control: no-cache`, since the
        next selection changes what this names.
      parameters:
        - $ref: "#/components/parameters/Launch"
        - { name: format, in: query, required: false, schema: { type: string, enum: [json, csv] } }
        - { name: view, in: query, required: false, schema: { type: string, enum: [full, light], default: full } }
        - $ref: "#/components/parameters/AcceptEncoding"
      responses:
        "200":
          description: The selected version.
          headers:
            X-Chi-Table-Version: { schema: { type: integer } }
            X-Chi-Table-Selection: { schema: { type: string } }
            X-Chi-Table-Sha256: { schema: { type: string } }
          content:
            application/json:
              schema:
                description: "The full view (Version) or, with `?view=light`, the light one (VersionLight); a full body also fits the light schema, so anyOf."
                anyOf:
                  - { $ref: "#/components/schemas/Version" }
                  - { $ref: "#/components/schemas/VersionLight" }
            text/csv:
              schema: { type: string }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/selection:
    post:
      tags: [board]
      summary: Select the table that will fly (designer).
      description: |
        Appends an entry to the launch's selection log: who (the token's
        label and role), when, the version and its Chi Table SHA-256 as
        stored, and the note. The log is never edited; a new selection is a
        new entry, and the newest is in force. From then on every new
        balloon is checked automatically against this version, and the
        earlier balloons without a check of it are flown with it in the
        background (kind `selection`), so every balloon on the board has a
        verdict on the selected table. A version
        the launch does not have is 422 `version`, a note over 2000
        characters 422 `note`; nothing is stored then.

        **The guard.** A version that is not GO on the launch's newest
        balloon (the newest design posted) — NO-GO there, not judged (no
        limits, or the table could not be flown), or not checked on it at
        all — is refused with 409 `selection_not_go`, whose message names
        the version, the balloon and the failed indicators and whose
        `failed` lists the indicators (empty when it was not checked), and
        nothing is stored; unless the body says `"confirm": "no-go"` and
        gives a non-empty `note`. The entry then records what it was
        confirmed over (`confirmed_over_no_go`). The verdict on the newest
        balloon is the one stored: the version's own fly-back when the
        balloon is its design's, else its assessment there without an
        engine out (automatic check, selection-time flight or posted).
      parameters:
        - $ref: "#/components/parameters/Launch"
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [version]
              properties:
                version: { type: integer, minimum: 1 }
                note: { type: string, maxLength: 2000, description: "Why; required (not blank) with `confirm`." }
                confirm: { type: string, enum: [no-go], description: "Select a version that is not GO on the newest balloon anyway (with a note); any other value is 422 `confirm`." }
      responses:
        "201":
          description: The entry appended.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Selection" }
        "400": { $ref: "#/components/responses/BadJson" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409":
          description: "`selection_not_go`: the version is not GO on the newest balloon and the request did not confirm it (nothing stored)."
          content:
            application/json:
              schema: { $ref: "#/components/schemas/Error" }
              example:
                error:
                  code: selection_not_go
                  message: 'version 1 is NO-GO on the newest balloon B3: over the limit on q_alpha_total_pa_deg; to select it anyway send "confirm": "no-go" with a note saying why'
                  failed: [q_alpha_total_pa_deg]
        "422": { $ref: "#/components/responses/Invalid" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "503": { $ref: "#/components/responses/Unavailable" }
    get:
      tags: [board]
      summary: The table in force and the selection log.
      parameters:
        - $ref: "#/components/parameters/Launch"
      responses:
        "200":
          description: The selection.
          content:
            application/json:
              schema:
                type: object
                properties:
                  launch: { type: string }
                  in_force:
                    type: [object, "null"]
                    description: "null while the launch has no version."
                    properties:
                      version: { type: integer }
                      version_url: { type: string }
                      source: { type: string, enum: [selection, latest] }
                  current: { oneOf: [{ $ref: "#/components/schemas/Selection" }, { type: "null" }] }
                  history: { type: array, items: { $ref: "#/components/schemas/Selection" }, description: "Newest first." }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/assessments:
    get:
      tags: [board]
      summary: The launch's stored assessments, oldest first.
      description: |
        Automatic checks (kind `automatic`: the launch's selected table
        flown on each new balloon's prepared environment when its design
        job starts, one per job, `job_id` set) and posted assessments
        (kind `posted`). Each is stored once with its verdict and never
        changed.
      parameters:
        - $ref: "#/components/parameters/Launch"
      responses:
        "200":
          description: The assessments.
          content:
            application/json:
              schema:
                type: object
                properties:
                  launch: { type: string }
                  assessments: { type: array, items: { $ref: "#/components/schemas/StoredAssessment" } }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/assessments/{id}:
    get:
      tags: [board]
      summary: One stored assessment.
      parameters:
        - $ref: "#/components/parameters/Launch"
        - { name: id, in: path, required: true, schema: { type: string, format: uuid } }
      responses:
        "200":
          description: The assessment.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/StoredAssessment" }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/protections:
    get:
      tags: [board]
      summary: The launch's statistical load checks (summaries), oldest first.
      description: |
        The table in force flown on N wind changes drawn from each balloon's
        measured wind for the time from its release to the planned launch
        (docs/MODEL.md §10), made on an idle worker after the deterministic
        check and stored once per (table, balloon) with its spec and seed.
      parameters:
        - $ref: "#/components/parameters/Launch"
      responses:
        "200":
          description: The checks.
          content:
            application/json:
              schema:
                type: object
                properties:
                  launch: { type: string }
                  protections: { type: array, items: { $ref: "#/components/schemas/ProtectionSummary" } }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/protections/{id}:
    get:
      tags: [board]
      summary: One statistical load check in full.
      description: |
        The summary, with `spec` (the engine's ProtectionSpec: draws, seed,
        month, hours, percentile, decorrelation_time_h,
        correlation_length_m) and `result` (the engine's ProtectionResult as
        stored, every draw's peak per indicator): `chango protect` or the
        engine's `protect` with this spec, the table and the balloon's case
        draws the same result bit for bit.
      parameters:
        - $ref: "#/components/parameters/Launch"
        - { name: id, in: path, required: true, schema: { type: string, format: uuid } }
      responses:
        "200":
          description: The check.
          content:
            application/json:
              schema:
                allOf:
                  - { $ref: "#/components/schemas/ProtectionSummary" }
                  - type: object
                    properties:
                      job_id: { type: string, format: uuid }
                      result: { type: object }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/protections/{id}/plot.svg:
    get:
      tags: [plots]
      summary: The plot of a stored statistical check (each indicator's peak over the draws as a histogram, the limit, the judged percentile and the balloon's own peak; the verdict, draws, seed and time span at the top).
      description: |
        The `plot_url` of a ProtectionSummary, drawn from the stored result.
      parameters:
        - $ref: "#/components/parameters/Launch"
        - { name: id, in: path, required: true, schema: { type: string, format: uuid } }
        - $ref: "#/components/parameters/IfNoneMatch"
      responses:
        "200": { $ref: "#/components/responses/Svg" }
        "304": { description: Not modified (the ETag matched). }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/chi-tables/{version}/engine-out-fit:
    post:
      tags: [chi-tables]
      summary: Fit the engine-out pitch coefficients (c1, c2) on this version (docs/MODEL.md §9), as a job on the workers.
      description: |
        Checks the body against the version's case and flies each case once
        at the start coefficients (the flights the fit makes before its
        first iteration): a fit that cannot start (a case whose nominal
        flight to its engine out fails, field `engine_out_times_s[i]`, or
        whose engine-out flight with the start coefficients cannot reach
        SRB separation, field `start`) is refused 422 instead of queued to
        fail. A launch with `max_queued_fits_per_launch` (16) fits queued
        is refused 429 `launch_fit_queue_full` + `Retry-After`. Then it
        stores the fit queued with the version it fits on and that
        version's table SHA-256; answers 202 with its URL. A worker fits
        (c1, c2) minimising the summed §6 cost at separation over the
        engine-out cases, each flown as the engine-out flight (the table up
        to t_eo, the modified table after), by Levenberg–Marquardt (default)
        or the heritage Powell, and stores the result once; a stored fit is
        never changed. Designs always come first: workers take a fit only
        when no design waits, and a running fit runs waiting designs between
        two of its iterations. A fit past the job timeout fails. Nothing is
        stored for a refused post.
      parameters:
        - $ref: "#/components/parameters/Launch"
        - $ref: "#/components/parameters/Version"
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/EngineOutFitRequest" }
      responses:
        "202":
          description: Accepted; the fit is queued.
          headers:
            Location: { schema: { type: string }, description: The fit URL. }
          content:
            application/json:
              schema: { $ref: "#/components/schemas/EngineOutFit" }
        "400": { $ref: "#/components/responses/BadJson" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429":
          description: "This launch has `max_queued_fits_per_launch` fits queued (code `launch_fit_queue_full`); nothing stored; retry after `Retry-After` seconds; or too many failed tokens from this address (code `too_many_failures`)."
          headers:
            Retry-After: { schema: { type: integer } }
          content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/engine-out-fits/{id}:
    get:
      tags: [chi-tables]
      summary: An engine-out fit's state and, once succeeded, its result.
      parameters:
        - { name: id, in: path, required: true, schema: { type: string, format: uuid }, description: The fit id. }
      responses:
        "200":
          description: The fit.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/EngineOutFit" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
    delete:
      tags: [chi-tables]
      summary: Cancel a queued or running engine-out fit.
      description: |
        The fit becomes `cancelled` at once (GET shows it, with
        `finished_at` and no result); a running fit stops before its next
        flight on this replica, or at its next lease renewal on another,
        and stores nothing. A fit that has finished is not changed: 409.
        Needs a designer token.
      parameters:
        - { name: id, in: path, required: true, schema: { type: string, format: uuid }, description: The fit id. }
      responses:
        "200":
          description: Cancelled.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/EngineOutFit" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }

  /v1/launches/{launch}/chi-tables/{version}/plot.svg:
    get:
      tags: [plots]
      summary: The Chi Table as an SVG plot (roll, pitch, yaw, throttle against delta altitude in kft, events marked).
      description: |
        The heading names the launch, the version and its balloon, the
        mission and month, and the first 12 characters of the table's
        SHA-256; the legend names each version with its SHA-256 head.
      parameters:
        - $ref: "#/components/parameters/Launch"
        - $ref: "#/components/parameters/Version"
        - { name: compare, in: query, required: false, schema: { type: string }, description: "Another version of the same launch (a number or `latest`) drawn dashed over it." }
        - $ref: "#/components/parameters/IfNoneMatch"
      responses:
        "200": { $ref: "#/components/responses/Svg" }
        "304": { description: Not modified (the ETag matched). }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/chi-tables/{version}/design-space.svg:
    get:
      tags: [plots]
      summary: The section-6 cost over (launch azimuth, pitch rate) around the solution as filled log contours, with the Powell path.
      description: |
        The design is re-run with every evaluated point recorded (it is
        deterministic, so it reproduces the stored solution), then J is
        evaluated on a 25 x 25 grid over the box holding the path. CPU work
        off the async runtime, computed once per version and cached in
        memory; the first request takes seconds.
      parameters:
        - $ref: "#/components/parameters/Launch"
        - $ref: "#/components/parameters/Version"
        - $ref: "#/components/parameters/IfNoneMatch"
      responses:
        "200": { $ref: "#/components/responses/Svg" }
        "304": { description: Not modified (the ETag matched). }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/chi-tables/{version}/winds.svg:
    get:
      tags: [plots]
      summary: The winds the version was designed on (measured, monthly mean, prepared; north and east against altitude).
      parameters:
        - $ref: "#/components/parameters/Launch"
        - $ref: "#/components/parameters/Version"
        - $ref: "#/components/parameters/IfNoneMatch"
      responses:
        "200": { $ref: "#/components/responses/Svg" }
        "304": { description: Not modified (the ETag matched). }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/launches/{launch}/chi-tables/{version}/assessments/{id}/plot.svg:
    get:
      tags: [plots]
      summary: The plot of a stored assessment (q·alpha_t, q·|beta| and alpha_t against time on the design environment and the balloon, with the verdict's limits over their ranges, its judged peaks, GO/NO-GO and the margins, max q, separation and the engine out).
      description: |
        The `plot_url` of a stored assessment (posted, automatic or made at
        a selection): `id` is the assessment's own id. Drawn from what is
        stored with it (the flights' figure and the assessment's own
        `load_verdict`, so the plot's limits and judged peaks are the
        verdict's), so it answers after a restart and on every replica, the
        same bytes. 404 for an id that is no assessment of this version,
        and for one without a plot (its table could not be flown, or it was
        stored before plots were).
      parameters:
        - $ref: "#/components/parameters/Launch"
        - $ref: "#/components/parameters/Version"
        - { name: id, in: path, required: true, schema: { type: string, format: uuid } }
        - $ref: "#/components/parameters/IfNoneMatch"
      responses:
        "200": { $ref: "#/components/responses/Svg" }
        "304": { description: Not modified (the ETag matched). }
        "400": { $ref: "#/components/responses/BadRequest" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/montecarlo:
    post:
      tags: [montecarlo]
      summary: Start a Monte Carlo set (docs/MODEL.md §13.2) as a job whose cases run on the design workers of every replica.
      description: |
        Checks the body (the engine's `SetSpec` rules, the mission), prepares
        the set (its nominal Powell design: a mission that cannot be designed
        for the month is refused here) and stores it queued, split into
        chunks of `CHANGO_MC_CHUNK_CASES` cases (default 16) that workers and
        replicas claim like design jobs. Case i is a pure function of the
        spec and i, so the outcome stored for it is the same whichever worker
        or replica ran it. Designs always come first: a worker takes a chunk
        only when no design is waiting, and a running chunk gives way to a
        design between two cases. With `key`, posting the same key again
        answers 200 with its set (409 if the mission or spec differ).
        With `max_queued_sets` (16) sets queued, a new set is refused 429
        `montecarlo_queue_full` + `Retry-After` before its nominal design.
        Nothing is stored for a refused post.
      requestBody:
        required: true
        content:
          application/json:
            schema: { $ref: "#/components/schemas/MonteCarloRequest" }
      responses:
        "202":
          description: Accepted; the set is queued.
          headers:
            Location: { schema: { type: string }, description: The set URL. }
          content:
            application/json:
              schema: { $ref: "#/components/schemas/MonteCarloSet" }
        "200":
          description: This key was posted before (same mission and spec); its set.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/MonteCarloSet" }
        "400": { $ref: "#/components/responses/BadJson" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "409": { $ref: "#/components/responses/Conflict" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "415": { $ref: "#/components/responses/UnsupportedMediaType" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429":
          description: "`max_queued_sets` sets are queued (code `montecarlo_queue_full`); nothing stored; retry after `Retry-After` seconds; or too many failed tokens from this address (code `too_many_failures`)."
          headers:
            Retry-After: { schema: { type: integer } }
          content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/montecarlo/{id}:
    get:
      tags: [montecarlo]
      summary: A set's state and progress; once succeeded, its summary and plot URLs.
      parameters:
        - $ref: "#/components/parameters/SetId"
      responses:
        "200":
          description: The set.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/MonteCarloSet" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
    delete:
      tags: [montecarlo]
      summary: Cancel a queued or running set.
      description: |
        The set becomes `cancelled` at once; no further chunk is claimed,
        and running chunks stop after their current case and store
        nothing more. The outcomes stored before stay.
      parameters:
        - $ref: "#/components/parameters/SetId"
      responses:
        "200":
          description: Cancelled.
          content:
            application/json:
              schema: { $ref: "#/components/schemas/MonteCarloSet" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/Forbidden" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/Conflict" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/montecarlo/{id}/cases:
    get:
      tags: [montecarlo]
      summary: The stored case outcomes, one JSON object a line, in index order.
      description: |
        Each line is the engine's `CaseOutcome` (`index`, `draw`, `design`,
        `flight`, `error`), streamed from the store a page at a time; while
        the set runs, the outcomes stored so far. Any case can be re-run by
        its index (`chango montecarlo` with the set's spec).
      parameters:
        - $ref: "#/components/parameters/SetId"
      responses:
        "200":
          description: JSON lines.
          content:
            application/x-ndjson:
              schema: { type: string }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/montecarlo/{id}/plots/iterations.svg:
    get:
      tags: [montecarlo, plots]
      summary: The iteration-count histogram of a succeeded set (from its summary).
      parameters:
        - $ref: "#/components/parameters/SetId"
        - $ref: "#/components/parameters/IfNoneMatch"
      responses:
        "200": { $ref: "#/components/responses/SetSvg" }
        "304": { description: Not modified (the ETag matched). }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/NotDone" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/montecarlo/{id}/plots/separation_errors.svg:
    get:
      tags: [montecarlo, plots]
      summary: The separation errors (altitude rate, heading) of every case of a succeeded set.
      parameters:
        - $ref: "#/components/parameters/SetId"
        - $ref: "#/components/parameters/IfNoneMatch"
      responses:
        "200": { $ref: "#/components/responses/SetSvg" }
        "304": { description: Not modified (the ETag matched). }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/NotDone" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /v1/montecarlo/{id}/plots/alpha_peaks.svg:
    get:
      tags: [montecarlo, plots]
      summary: The distributions of the second-wind flights' peak alpha_t and q·alpha_t of a succeeded set.
      parameters:
        - $ref: "#/components/parameters/SetId"
        - $ref: "#/components/parameters/IfNoneMatch"
      responses:
        "200": { $ref: "#/components/responses/SetSvg" }
        "304": { description: Not modified (the ETag matched). }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "409": { $ref: "#/components/responses/NotDone" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /:
    get:
      tags: [plots]
      summary: The read-only operations page (HTML, no external assets, refreshes itself every 10 s).
      description: |
        Health (workers busy, and whether designing or on Monte Carlo
        chunks), jobs in flight with their progress (design jobs and this
        replica's running Monte Carlo chunks), every launch's versions
        newest first (balloon id, PMBT, convergence, separation errors,
        SHA-256) and the latest version's Chi Table plot inline; above the
        launches, each launch's board link with its verdict now (the
        selected table on the newest balloon). A reader token or a browser
        session is enough.
      security: [{ bearer: [] }, { session: [] }]
      responses:
        "200":
          description: The page.
          content:
            text/html:
              schema: { type: string }
        "303": { description: "A browser (Accept text/html) without a session: to /login." }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /launches/{launch}:
    get:
      tags: [board]
      summary: The launch-day board (HTML, no external assets, large type).
      description: |
        At the top the verdict of the selected table on the newest balloon
        (`section#verdict`: GO/NO-GO in large type, PENDING in its own blue
        while a check is not finished, NO TABLE SELECTED, or STALE in grey
        with why: `data-stale="connection"` set by the page after 2 poll
        periods without an answer, `data-stale="balloon-age"` when the
        newest balloon is older than `board_max_balloon_age_min`), with
        when and on which balloon it was checked (`.age`) and the newest
        balloon's warnings (`#verdict-warnings`); then, for designers, the
        selection form pre-filled with the version in force, beside the
        versions' list (`#versions`, one `tr.version` per version with
        `data-verdict` on the newest balloon: GO, NO-GO, PENDING, NOT
        CHECKED, none; `data-needs-confirm`). Then the selected table and its SHA-256 with the selection
        log, the balloons with each one's verdict on the selected table and
        on its own design, the selected table's q·alpha_t peak per balloon
        against the limit (inline SVG), the wind change from the balloon
        the selected table was designed on to the newest (inline winds
        plot) and the jobs in flight. Each balloon's row (`tr.balloon`)
        has its warnings (`td[data-cell=warnings]`, one `.warning` with
        `data-code` each). The selection log marks an entry confirmed
        over NO-GO (`tr.log-entry[data-over-no-go=true]`). The live part
        is polled every 5 s from `…/live`.
        A bearer token or a browser session (`/login`); a browser without
        either is sent to `/login`.
      security: [{ bearer: [] }, { session: [] }]
      parameters:
        - $ref: "#/components/parameters/Launch"
      responses:
        "200":
          description: The board.
          content:
            text/html:
              schema: { type: string }
        "303": { description: "A browser without a session: to /login?next=…" }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /launches/{launch}/live:
    get:
      tags: [board]
      summary: The board's live part (an HTML fragment the board polls).
      description: |
        The verdict block, the versions' list and the rest of the board,
        with an `ETag` (the first 16 bytes of the fragment's SHA-256). A
        poll whose `If-None-Match` names the current one is answered 304
        with no body: the board's script sends it, so an unchanged board
        costs a few hundred bytes of headers per poll instead of the whole
        fragment (over a megabyte with a dense version's wind figure).
      security: [{ bearer: [] }, { session: [] }]
      parameters:
        - $ref: "#/components/parameters/Launch"
        - { name: If-None-Match, in: header, required: false, schema: { type: string } }
      responses:
        "200":
          description: The fragment.
          headers:
            ETag: { schema: { type: string } }
          content:
            text/html:
              schema: { type: string }
        "303": { description: "A browser (Accept text/html) without a session: to /login." }
        "304":
          description: Unchanged since the `ETag` given; no body.
          headers:
            ETag: { schema: { type: string } }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "404": { $ref: "#/components/responses/NotFound" }
        "422": { $ref: "#/components/responses/Invalid" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /launches/{launch}/selection:
    post:
      tags: [board]
      summary: The board's selection form (designer; a browser form post).
      description: |
        `application/x-www-form-urlencoded`: `version`, `note` and `csrf`,
        the session's CSRF token the board puts in the form. Refused 403
        when the token or the `Origin` does not match (and, by the
        `SameSite=Strict` cookie, a cross-site post carries no session);
        otherwise as `POST /v1/launches/{launch}/selection`, answered with
        303 back to the board (or an HTML page naming the field). A version
        not GO on the newest balloon is answered 409 with the confirmation
        step (`#confirm-form`: it names the failed indicators in
        `#confirm-failed` and asks for a note); its form posts the same
        version with `confirm=no-go` and the note.
      security: [{ bearer: [] }, { session: [] }]
      parameters:
        - $ref: "#/components/parameters/Launch"
      requestBody:
        required: true
        content:
          application/x-www-form-urlencoded:
            schema:
              type: object
              required: [version, csrf]
              properties:
                version: { type: integer }
                note: { type: string }
                csrf: { type: string }
                confirm: { type: string, enum: [no-go], description: "Select a version not GO on the newest balloon (with a note)." }
      responses:
        "303": { description: "Selected: back to the board." }
        "409": { description: "The version is not GO on the newest balloon: the confirmation step (HTML)." }
        "401": { $ref: "#/components/responses/Unauthorized" }
        "403": { $ref: "#/components/responses/FormForbidden" }
        "404": { $ref: "#/components/responses/FormRefused" }
        "409": { $ref: "#/components/responses/FormRefused" }
        "422": { $ref: "#/components/responses/FormRefused" }
        "429": { $ref: "#/components/responses/TooManyFailures" }
        "413": { $ref: "#/components/responses/TooLarge" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /login:
    get:
      tags: [board]
      summary: The login form (a token, typed in).
      security: []
      parameters:
        - { name: next, in: query, required: false, schema: { type: string }, description: "Where to go after logging in (a path on this service)." }
      responses:
        "200":
          description: The form.
          content:
            text/html:
              schema: { type: string }
    post:
      tags: [board]
      summary: Open a browser session with a token.
      description: |
        Form fields `token` and `next`. A known token opens a server-side
        session (12 h; ended by logout or the token's removal from the
        tokens file, which is read again when it changes; kept in the
        store as digests only, so it survives a restart) and sets
        the cookie `chango_session` (`HttpOnly; SameSite=Strict; Path=/`,
        and `Secure` when the request came over TLS through a proxy that
        says so with `X-Forwarded-Proto: https` or `Forwarded: proto=https`).
      security: []
      requestBody:
        required: true
        content:
          application/x-www-form-urlencoded:
            schema:
              type: object
              required: [token]
              properties:
                token: { type: string }
                next: { type: string }
      responses:
        "303":
          description: "Logged in; to `next` when it is a path of this site (after percent-decoding once: one leading `/`, no `//`, no backslash, only visible ASCII), else to `/`."
          headers:
            Set-Cookie: { schema: { type: string } }
        "401": { description: "Unknown token: the form again, saying so (no cookie)." }
        "403": { description: "Posted from another origin." }
        "429":
          description: "Too many failed tokens from this address (code `too_many_failures`); no token is looked at until `Retry-After` seconds pass."
          headers:
            Retry-After: { schema: { type: integer } }
          content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
        "413": { $ref: "#/components/responses/TooLarge" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /kiosk:
    get:
      tags: [board]
      summary: A wall display's link (a reader token opens a session).
      description: |
        `token` must be a `reader` token: it opens a browser session as
        the login form does and the answer redirects to `next` (a path of
        this site, default `/`) with the session cookie, so the board's
        address carries no token. A designer token is refused (a wall
        display must never write). The query is never logged.
      security: []
      parameters:
        - { name: token, in: query, required: true, schema: { type: string } }
        - { name: next, in: query, required: false, schema: { type: string } }
      responses:
        "303":
          description: "Logged in; to `next`. `Referrer-Policy: no-referrer`."
          headers:
            Set-Cookie: { schema: { type: string } }
        "401":
          description: "Unknown token (HTML, no cookie)."
          content: { text/html: { schema: { type: string } } }
        "403":
          description: "A designer token (HTML, no cookie)."
          content: { text/html: { schema: { type: string } } }
        "429":
          description: "Too many failed tokens from this address (code `too_many_failures`)."
          headers:
            Retry-After: { schema: { type: integer } }
          content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
        "503":
          description: "The store cannot keep the session (code `store_unavailable`)."
          headers:
            Retry-After: { schema: { type: integer } }
          content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
  /logout:
    post:
      tags: [board]
      summary: End the browser session (form field `csrf`).
      security: []
      requestBody:
        required: true
        content:
          application/x-www-form-urlencoded:
            schema:
              type: object
              properties:
                csrf: { type: string }
      responses:
        "303": { description: "To /login; the cookie cleared." }
        "403": { description: "The CSRF token does not match: the session stays." }
        "413": { $ref: "#/components/responses/TooLarge" }
        "503": { $ref: "#/components/responses/Unavailable" }
  /static/ops.js:
    get:
      tags: [board]
      summary: The operations page's script (records each inline plot's decoded size in the DOM).
      security: []
      responses:
        "200":
          description: The script.
          content:
            text/javascript:
              schema: { type: string }
  /static/board.js:
    get:
      tags: [board]
      summary: The board's script (polls the live part; same origin, so the pages need no inline script).
      security: []
      responses:
        "200":
          description: The script.
          content:
            text/javascript:
              schema: { type: string }

components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
    session:
      type: apiKey
      in: cookie
      name: chango_session
      description: "A browser session opened at /login: the pages, and GET on /v1 (writes on /v1 always need a bearer token)."
  parameters:
    Launch:
      name: launch
      in: path
      required: true
      description: "Launch id, 1-64 of A-Z a-z 0-9 . _ - (not starting with '.'); another is 422 `invalid` with `field: launch`."
      example: artemis-2
      schema: { type: string, pattern: "^[A-Za-z0-9_-][A-Za-z0-9._-]{0,63}$" }
    Version:
      name: version
      in: path
      required: true
      description: A version number from 1, or `latest`.
      schema: { type: string }
      example: "1"
    JobId:
      name: id
      in: path
      required: true
      schema: { type: string, format: uuid }
    SetId:
      name: id
      in: path
      required: true
      description: The Monte Carlo set id.
      schema: { type: string, format: uuid }
    IfNoneMatch:
      name: If-None-Match
      in: header
      required: false
      description: An ETag from an earlier answer (weak comparison; `*` matches); 304 when it is the current ETag for the coding this request negotiates.
      schema: { type: string }
    AcceptEncoding:
      name: Accept-Encoding
      in: header
      required: false
      description: "`gzip` and/or `br` (weights honoured, br on a tie); the body comes in that coding with its own ETag."
      schema: { type: string }
  responses:
    Svg:
      description: An SVG image (deterministic bytes; text as plain `<text>` elements), with an ETag (the SHA-256 of the SVG, `-gzip`/`-br` for those codings).
      headers:
        ETag: { schema: { type: string } }
      content:
        image/svg+xml:
          schema: { type: string }
    SetSvg:
      description: An SVG image of a finished set (deterministic bytes), with an ETag.
      headers:
        ETag: { schema: { type: string } }
      content:
        image/svg+xml:
          schema: { type: string }
    NotDone:
      description: The set has not succeeded (queued, running, failed or cancelled), so it has no plots (code `conflict`).
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    BadJson:
      description: The body is not JSON (code `bad_json`), naming where it broke.
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    BadRequest:
      description: A malformed path parameter (code `bad_request`).
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    Invalid:
      description: A field of the wrong type or outside its rule (code `invalid`); `field` names it.
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    Unauthorized:
      description: No or unknown bearer token (failures counted per address; see 429 `too_many_failures` in the description above).
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    FormForbidden:
      description: "A reader's token (the JSON error, code `forbidden`), or the CSRF token or Origin does not match (an HTML page saying so)."
      content:
        text/html: { schema: { type: string } }
        application/json: { schema: { $ref: "#/components/schemas/Error" } }
    FormRefused:
      description: "Refused as `POST /v1/launches/{launch}/selection` would be (unknown launch 404, `selection_not_go` 409, a bad version or note 422): an HTML page naming why, with a link back to the board; a malformed launch id is the JSON error (422 `invalid`, field `launch`)."
      content:
        text/html: { schema: { type: string } }
        application/json: { schema: { $ref: "#/components/schemas/Error" } }
    Unavailable:
      description: "Try again after `Retry-After` seconds: the store cannot do what the request needs (code `store_unavailable`, naming the backend; nothing stored), the request took longer than `request_timeout_s` (code `timeout`; a body that stops arriving included), or the connection cap is reached (code `too_many_connections`)."
      headers:
        Retry-After: { schema: { type: integer } }
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    TooManyFailures:
      description: "Too many failed tokens from this address (code `too_many_failures`): while it is blocked no token is looked at, a right one included, until `Retry-After` seconds pass (see the description above)."
      headers:
        Retry-After: { schema: { type: integer } }
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    Forbidden:
      description: The token's role may not use this route (a reader on a write route).
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    NotFound:
      description: Unknown launch, version, job, mission, Monte Carlo set or engine-out fit.
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    Conflict:
      description: The job or set has already finished, or a Monte Carlo key belongs to another set (code `conflict`).
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    TooLarge:
      description: "The body is over `body_limit_bytes` (default 4 MiB): code `payload_too_large`, JSON on every route, the form routes included."
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    UnsupportedMediaType:
      description: The body is not `application/json`.
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    LaunchQueueFull:
      description: This launch has `max_queued_per_launch` designs queued (code `launch_queue_full`); nothing stored; retry after `Retry-After` seconds. Other launches are served. Also `too_many_failures`, as on every route that looks at a token (TooManyFailures).
      headers:
        Retry-After: { schema: { type: integer } }
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    QueueFull:
      description: The design queue is full (code `queue_full`), or the store cannot write (code `store_unavailable`, naming the backend), or the request took longer than `request_timeout_s` (code `timeout`); nothing stored; retry after `Retry-After` seconds.
      headers:
        Retry-After: { schema: { type: integer } }
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    TooManyConnections:
      description: "The connection cap is reached (code `too_many_connections`, `Retry-After: 1`): any route but /healthz, /readyz and /metrics, on a reserve connection."
      headers:
        Retry-After: { schema: { type: integer } }
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
    NotReady:
      description: "Not ready (code `not_ready`, `Retry-After: 5`); the message and a `problems` list name what is missing (the store cannot write, its schema is not this binary's, a worker died, no mission), with the `database` object of the 200."
      content: { application/json: { schema: { $ref: "#/components/schemas/Error" } } }
  schemas:
    Error:
      type: object
      required: [error]
      properties:
        error:
          type: object
          required: [code, message]
          properties:
            code: { type: string }
            message: { type: string }
            field: { type: string, description: Dotted path of the request field at fault. }
            failed: { type: array, items: { type: string }, description: "`selection_not_go` only: the indicators that failed on the newest balloon (empty when the version was not checked there)." }
    DesignRequest:
      type: object
      additionalProperties: false
      required: [mission, balloon]
      description: Give the profile as exactly one of `profile` (JSON levels) and `sounding` (text).
      properties:
        mission: { type: string, description: "Mission id (GET /v1/missions)." }
        pmbt_f: { type: number, minimum: 0, maximum: 120, description: "PMBT [deg F]; default: the mission's for the month." }
        balloon:
          type: object
          additionalProperties: false
          required: [id, release_time]
          properties:
            id: { type: string, description: "With the launch, the idempotency key." }
            release_time: { type: string, format: date-time }
        profile: { $ref: "#/components/schemas/MeasuredProfile" }
        sounding:
          type: string
          description: |
            Sounding text in any of these formats, told from the content:
            a University of Wyoming TEXT:LIST page (HTML as the browser saves
            it, or its text), Iowa Environmental Mesonet RAOB JSON
            (`profiles[].profile[]`), NOAA IGRA v2 station data, CSV with a
            header naming each column and unit (`pressure_hPa`,
            `geopotential height_m`, `temperature_C`,
            `wind direction_degree`, `wind speed_m/s`; unit words hPa/mb/Pa,
            m/km/ft, C/K/F, m/s/kt/knot are honoured, others refused by
            name), whitespace columns with a header (PRES HGHT TEMP DWPT
            DRCT SKNT), or the JSON levels body as text. Checked like
            `profile` (plausibility: hydrostatic consistency, temperature
            and pressure envelopes, lapse rate, density, wind shear); a
            failure is a 422 naming the line, level and rule.
        sounding_pick:
          type: string
          description: |
            Which sounding of a multi-sounding `sounding`: an IEM document's
            station (`KTBW`), an IGRA2 header's date and hour
            (`2010 06 01 12`). Required when the document holds several.
        month: { type: integer, minimum: 1, maximum: 12, description: "Default: the release time's month (UTC)." }
        planned_launch_time: { type: string, format: date-time, description: "The launch's planned time: a release more than 6 h from it is warned about (warning `release_time_far_from_planned`)." }
        blend_fraction: { type: number, minimum: 0, maximum: 1, description: "Wind blend fraction b toward the monthly mean (docs/MODEL.md §11)." }
        atmosphere_from:
          type: object
          additionalProperties: false
          required: [version]
          description: |
            Only with a profile that gives winds only (a wind profiler's):
            the launch's balloon version whose atmosphere (and winds outside
            the profiler's range) it uses. Default: the launch's latest
            version. PMBT, when the post gives none, is that version's.
          properties:
            version: { type: integer, minimum: 1 }
        solver:
          type: object
          additionalProperties: false
          properties:
            ftol: { type: number, exclusiveMinimum: 0 }
            cost_tolerance: { type: number, minimum: 0 }
            max_iterations: { type: integer, minimum: 1, maximum: 1000 }
    MonteCarloRequest:
      type: object
      additionalProperties: false
      required: [cases, seed, month]
      description: The engine's `SetSpec` (docs/MODEL.md §13.2) plus the mission and an optional idempotency key.
      properties:
        mission: { type: string, description: "Mission id (GET /v1/missions); default sls-block1-reference." }
        key: { type: string, description: "Idempotency key, 1-64 of A-Z a-z 0-9 . _ -: the same key returns its set." }
        cases: { type: integer, minimum: 1, maximum: 100000 }
        seed: { type: integer, minimum: 0, description: "Set seed (u64): case i draws from (seed, i) alone." }
        month: { type: integer, minimum: 1, maximum: 12 }
        solver: { type: string, enum: [powell, newton], default: powell, description: "Solver of every case's design (Newton warm-starts from the nominal Powell design)." }
        dispersions:
          type: object
          additionalProperties: false
          description: |
            Each part optional, each with `enabled` and its parameters (see
            `src/engine/montecarlo/dispersion.rs` for the models and defaults):
            `wind` {correlation_length_m}, `wind_change` {hours,
            decorrelation_time_h, correlation_length_m}, `atmosphere`
            {correlation_length_m}, `pmbt` {sd_f, min_f, max_f}, `srb`
            {thrust_sd_fraction, burn_rate_sd_fraction}, `core`
            {thrust_sd_fraction, flow_sd_fraction}, `liftoff_mass` {sd_kg}.
            A rule broken is refused naming the field, e.g.
            `dispersions.pmbt.sd_f`.
          properties:
            wind: { type: object }
            wind_change: { type: object }
            atmosphere: { type: object }
            pmbt: { type: object }
            srb: { type: object }
            core: { type: object }
            liftoff_mass: { type: object }
    EngineOutFitRequest:
      type: object
      additionalProperties: false
      description: Every field optional (`{}` fits the mission's default cases with Levenberg–Marquardt).
      properties:
        solver: { type: string, enum: [lm, levenberg_marquardt, powell], default: lm, description: "Levenberg–Marquardt on the stacked weighted residuals in variables scaled by the heritage steps, or the heritage Powell on the summed cost (slow: minutes)." }
        engine_out_times_s:
          type: array
          minItems: 1
          maxItems: 100
          items: { type: number }
          description: "Engine-out times since liftoff [s], strictly increasing, each 0 < t < t_sep - t_lo (field `engine_out_times_s[i]`); default every 10 s from 10 s after liftoff to 10 s before separation."
        start:
          type: object
          additionalProperties: false
          required: [c1_deg_per_ft, c2_deg_per_ft2]
          description: Start coefficients (default the mission's).
          properties:
            c1_deg_per_ft: { type: number }
            c2_deg_per_ft2: { type: number }
        launch_slip_min: { type: number, description: "Fit on the table with this launch slip's yaw bias (docs/MODEL.md §8); default the table as designed." }
    EngineOutFit:
      type: object
      required: [id, url, state, launch, version, version_url, chi_table_sha256, request, attempt, created_at]
      properties:
        id: { type: string, format: uuid }
        url: { type: string }
        state: { type: string, enum: [queued, running, succeeded, failed, cancelled] }
        launch: { type: string }
        version: { type: integer, description: The version fitted on. }
        version_url: { type: string }
        chi_table_sha256: { type: string, description: "That version's table SHA-256." }
        request: { type: object, description: "The request as run, every default filled in (solver, engine_out_times_s, start, launch_slip_min)." }
        attempt: { type: integer, description: Times a worker started it. }
        created_at: { type: string, format: date-time }
        started_at: { type: string, format: date-time }
        finished_at: { type: string, format: date-time }
        error: { type: string, description: Why it failed. }
        result:
          type: object
          description: Once succeeded, the engine's fit.
          properties:
            c1_deg_per_ft: { type: number }
            c2_deg_per_ft2: { type: number }
            solver: { type: string, enum: [levenberg_marquardt, powell] }
            summed_cost: { type: number, description: "Summed §6 cost over the cases at the fit." }
            summed_cost_start: { type: number }
            start: { type: object }
            converged: { type: boolean }
            stop_reason: { type: string, description: "cost_reduction, small_step, cost_floor, gradient, max_iterations, no_progress (Levenberg–Marquardt); converged, max_iterations, brent_max_iterations (Powell)." }
            iterations: { type: integer }
            evaluations: { type: integer }
            flights: { type: integer, description: "Flights flown (setup flights to each t_eo included; the rest continue from t_eo)." }
            wall_s: { type: number }
            table_flown: { type: string }
            cases:
              type: array
              items:
                type: object
                properties:
                  t_eo_s: { type: number }
                  dh_eo_ft: { type: number }
                  cost: { type: number }
                  errors: { type: object, description: "{altitude_rate_m_s, heading_deg} with the fitted coefficients." }
                  cost_start: { type: number }
                  errors_start: { type: object }
    MonteCarloSet:
      type: object
      required: [id, url, state, mission, spec, created_at, progress, cases_url]
      properties:
        id: { type: string, format: uuid }
        url: { type: string }
        state: { type: string, enum: [queued, running, succeeded, failed, cancelled], description: "queued until a worker claims its first chunk." }
        mission: { type: string }
        key: { type: string }
        spec: { type: object, description: "The SetSpec as stored, every default filled in: with the mission it defines every case." }
        created_at: { type: string, format: date-time }
        started_at: { type: string, format: date-time, description: "First chunk claimed." }
        finished_at: { type: string, format: date-time }
        error: { type: string, description: "Why it failed, or that it was cancelled." }
        progress:
          type: object
          properties:
            cases_done: { type: integer, description: "Outcomes stored (never decreases)." }
            cases_total: { type: integer }
            fraction: { type: number }
            chunks_done: { type: integer }
            chunks_total: { type: integer }
        cases_url: { type: string, description: "The outcomes as JSON lines." }
        summary:
          type: object
          description: |
            Once succeeded: the engine's `Summary` of every outcome in index
            order (convergence, iteration histogram, percentiles of cost
            evaluations, separation errors and second-wind peaks, failures);
            `wall_time_s` is first claim to summary.
        plots:
          type: object
          description: Once succeeded, the plot URLs.
          properties:
            iterations: { type: string }
            separation_errors: { type: string }
            alpha_peaks: { type: string }
    MeasuredProfile:
      type: object
      additionalProperties: false
      required: [levels]
      properties:
        height_kind: { type: string, enum: [geopotential, geometric, ellipsoidal], default: geopotential }
        provenance: { type: object }
        levels:
          type: array
          description: |
            Lowest first, strictly increasing altitude. Each level: altitude_m
            or altitude_ft; at most one of pressure_pa / pressure_hpa, of
            temperature_k / temperature_c, and of a wind speed
            (wind_speed_m_s or wind_speed_kt, at most 150 m/s) with
            wind_direction_deg (from, clockwise from north) / wind_north_m_s
            with wind_east_m_s (toward); optional density_kg_m3; at least one
            quantity besides the height. Levels may lack a quantity (MODEL.md
            §11); two consecutive reports at the same pressure are merged by
            §11's rule. At least two complete levels, or, for a wind
            profiler's profile (no level gives a pressure, temperature or
            density), at least two levels with wind (and `min_profile_levels`
            of them) on a balloon version's atmosphere (`atmosphere_from`). The profile must pass
            the plausibility checks (hydrostatic consistency, temperature
            100-340 K, pressure 0.4-2.5 x USSA-76 at its height, lapse rate,
            density within 5 % of p/(R T), wind shear); a failure is a 422
            naming `profile.levels[i].<field as posted>` and the rule, in the
            units posted.
          items:
            type: object
            additionalProperties: false
            properties:
              altitude_m: { type: number }
              altitude_ft: { type: number }
              pressure_pa: { type: number, exclusiveMinimum: 0 }
              pressure_hpa: { type: number, exclusiveMinimum: 0 }
              temperature_k: { type: number, exclusiveMinimum: 0 }
              temperature_c: { type: number }
              density_kg_m3: { type: number, exclusiveMinimum: 0 }
              wind_speed_m_s: { type: number, minimum: 0, maximum: 150 }
              wind_speed_kt: { type: number, minimum: 0 }
              wind_direction_deg: { type: number, minimum: 0, maximum: 360 }
              wind_north_m_s: { type: number }
              wind_east_m_s: { type: number }
    Job:
      type: object
      required: [id, url, launch, balloon_id, state, attempt, created_at]
      properties:
        id: { type: string, format: uuid }
        url: { type: string }
        launch: { type: string }
        balloon_id: { type: string }
        state: { type: string, enum: [queued, running, succeeded, failed, cancelled] }
        attempt: { type: integer, description: Times a worker started it (a restart re-runs unfinished jobs). }
        warnings:
          type: array
          description: |
            Warnings about the profile, stored with the job and its version
            (and in the version listing's `warnings`): `wind_gap` (more than
            1500 m between levels with wind), `balloon_top_below_max_q` (top
            complete level below the reference flight's max-q altitude,
            13 682 m above the surface, the lowest level with a temperature
            and a pressure), `release_time_far_from_planned`
            (more than 6 h from `planned_launch_time`),
            `wind_change_from_previous_version` (r.m.s. wind change from the
            launch's latest version over 5-20 km above 10 m/s; the value is
            in the version's provenance `wind_change_from_previous`),
            `atmosphere_far_from_winds` (a wind profiler's scan more than 6 h
            from the release of the balloon whose atmosphere it uses), and
            what the sounding's reader did: `dropped_below_surface` (levels
            below the surface with neither a temperature nor a wind),
            `dropped_surface_row` (a lone hydrostatically inconsistent
            surface row), `duplicate_rows_merged` (a row printed twice),
            `half_missing_wind` (a direction without a speed or the reverse,
            read as no wind).
          items:
            type: object
            properties:
              code: { type: string }
              message: { type: string }
        created_at: { type: string, format: date-time }
        started_at: { type: string, format: date-time }
        finished_at: { type: string, format: date-time }
        progress:
          type: object
          properties:
            iteration: { type: integer }
            cost: { type: number }
            cost_evaluations: { type: integer }
        error: { type: string, description: The failure reason. }
        version: { type: integer }
        replica: { type: string, description: The replica that claimed it last (several may share a PostgreSQL database). }
        chi_table_url: { type: string }
        atmosphere_from:
          type: object
          description: "A wind profiler's job: the balloon version whose atmosphere its winds are put on (version, requested, via_version, balloon_id, release_time, chi_table_sha256, environment_sha256)."
    VersionSummary:
      type: object
      properties:
        version: { type: integer }
        url: { type: string }
        job_id: { type: string, format: uuid }
        balloon_id: { type: string }
        pmbt_f: { type: number }
        created_at: { type: string, format: date-time }
        solution:
          type: object
          properties:
            launch_azimuth_deg: { type: number }
            pitch_rate_deg_s: { type: number }
        converged: { type: boolean }
        reason: { type: [string, "null"], enum: [max_iterations, brent_max_iterations, null] }
        iterations: { type: integer }
        cost_evaluations: { type: integer }
        cost: { type: number }
        separation_errors:
          type: object
          properties:
            altitude_rate_m_s: { type: number }
            heading_deg: { type: number }
        load_verdict: { $ref: "#/components/schemas/LoadVerdict" }
        chi_table_sha256: { type: string }
        atmosphere_from_version: { type: integer, description: "A wind profiler's version only: the balloon version whose atmosphere it was designed on." }
    Version:
      type: object
      properties:
        launch: { type: string }
        version: { type: integer }
        url: { type: string }
        csv_url: { type: string }
        job_id: { type: string, format: uuid }
        balloon_id: { type: string }
        created_at: { type: string, format: date-time }
        chi_table_sha256: { type: string }
        provenance: { type: object, description: "mission, month, PMBT and its source, balloon, profile form, service version" }
        environment_url: { type: string, description: "`…/environment`: the request and environment alone." }
        request: { $ref: "#/components/schemas/DesignRequest" }
        environment: { type: object, description: "The prepared environment (docs/MODEL.md §12 `environment`)." }
        result: { $ref: "#/components/schemas/DesignResult" }
        load_verdict: { $ref: "#/components/schemas/LoadVerdict" }
    VersionLight:
      type: object
      description: "`?view=light`: the version without `request` and `environment`."
      properties:
        launch: { type: string }
        version: { type: integer }
        url: { type: string }
        csv_url: { type: string }
        environment_url: { type: string }
        job_id: { type: string, format: uuid }
        balloon_id: { type: string }
        created_at: { type: string, format: date-time }
        chi_table_sha256: { type: string }
        provenance: { type: object }
        result: { $ref: "#/components/schemas/DesignResult" }
        load_verdict: { $ref: "#/components/schemas/LoadVerdict" }
    VersionEnvironment:
      type: object
      description: "`…/environment`: what the version was designed on."
      properties:
        launch: { type: string }
        version: { type: integer }
        url: { type: string }
        csv_url: { type: string }
        environment_url: { type: string }
        job_id: { type: string, format: uuid }
        balloon_id: { type: string }
        created_at: { type: string, format: date-time }
        chi_table_sha256: { type: string }
        request: { $ref: "#/components/schemas/DesignRequest" }
        environment: { type: object, description: "The prepared environment (docs/MODEL.md §12 `environment`)." }
    DesignResult:
      type: object
      description: docs/MODEL.md §12's design result.
      properties:
        solution: { type: object }
        iterations: { type: integer }
        cost_evaluations: { type: integer }
        cost: { type: number }
        converged: { type: boolean }
        reason: { type: string }
        separation: { type: object }
        separation_errors: { type: object }
        events: { type: array, items: { type: object } }
        chi_table_sha256: { type: string }
        chi_table: { type: array, items: { $ref: "#/components/schemas/ChiRow" } }
    ChiRow:
      type: object
      properties:
        delta_altitude_ft: { type: number }
        roll_deg: { type: number }
        pitch_deg: { type: number }
        yaw_deg: { type: number }
        throttle_pct: { type: number }
        time_since_liftoff_s: { type: number }
        event: { type: string }
        mach: { type: number }
        dynamic_pressure_pa: { type: number }
        alpha_deg: { type: number }
        beta_deg: { type: number }
    LoadVerdict:
      type: [object, "null"]
      description: >
        The flight judged against its mission's `load_limits`: per indicator the
        peak inside the indicator's Mach or delta-altitude range, the limit, the
        margin (limit − peak) / limit × 100 % and where the peak occurs; GO when
        every indicator was reached and every margin is ≥ 0, else NO-GO with the
        failed indicators. On a version it is the fly-back of the new table on
        its own environment, computed once and stored with the version (null
        for a version stored before verdicts or whose mission is no longer
        configured); on an assessment, the flight of that assessment (the
        engine-out flight with engine_out_s).
      properties:
        verdict: { type: string, enum: [GO, NO-GO] }
        failed: { type: array, items: { type: string, enum: [q_alpha_total_pa_deg, q_beta_pa_deg, alpha_total_deg] } }
        indicators:
          type: array
          description: q·alpha_t [Pa·deg], q·|beta| [Pa·deg], alpha_t [deg], in that order.
          items:
            type: object
            properties:
              indicator: { type: string, enum: [q_alpha_total_pa_deg, q_beta_pa_deg, alpha_total_deg] }
              limit: { type: number }
              range_quantity: { type: string, enum: [mach, delta_altitude_m] }
              range: { type: array, items: { type: number }, minItems: 2, maxItems: 2 }
              range_time_s: { type: array, items: { type: number }, minItems: 2, maxItems: 2, description: "Times since liftoff of the first and the last sample judged (in the range); absent when the flight never entered it. The plot draws the limit over exactly these times." }
              peak:
                type: [object, "null"]
                description: null when the flight never entered the range (the indicator then fails).
                properties:
                  value: { type: number }
                  time_since_liftoff_s: { type: number }
                  delta_altitude_m: { type: number }
                  mach: { type: number }
              margin_pct: { type: [number, "null"] }
              within_limit: { type: boolean }
    Peak:
      type: object
      properties:
        value: { type: number }
        time_since_liftoff_s: { type: number }
    Selection:
      type: object
      properties:
        seq: { type: integer, description: "1, 2, … per launch in the order selections were made." }
        version: { type: integer }
        version_url: { type: string }
        chi_table_sha256: { type: string, description: "The selected version's table SHA-256, copied when selected." }
        note: { type: string }
        selected_by:
          type: object
          properties:
            label: { type: string, description: "The token's label in the tokens file (`local` with auth off)." }
            role: { type: string, enum: [designer, reader] }
        selected_at: { type: string, format: date-time }
        confirmed_over_no_go:
          type: [object, "null"]
          description: "The selection was confirmed (`confirm: no-go`) over a version not GO on the newest balloon: which balloon, the failed indicators and why; null when the version was GO there."
          properties:
            balloon_id: { type: string }
            failed: { type: array, items: { type: string } }
            reason: { type: string }
        prev_sha256: { type: string, description: "The previous entry's entry_sha256 (64 zeros for seq 1): the log is a hash chain that `chango verify` checks." }
        entry_sha256: { type: string, description: "SHA-256 of this entry's canonical bytes (ARCHITECTURE.md, the selection log's chain), which cover prev_sha256." }
    StoredAssessment:
      description: |
        An assessment as stored: the fields of an Assessment (without the
        history and, for an automatic check, without the engine-out
        fields) and the stored ones. `verdict` is the load
        verdict's word (`none` when the mission had no limits); a table that
        cannot be flown in the environment is `NO-GO` with `error` saying why.
      allOf:
        - { $ref: "#/components/schemas/Assessment" }
        - type: object
          properties:
            kind: { type: string, enum: [automatic, selection, posted], description: "automatic: the selected table on a new balloon, when its design job started; selection: a newly selected table flown on an earlier balloon, when it was selected; posted: POST …/assessments." }
            job_id: { type: [string, "null"], format: uuid, description: "Automatic: the balloon's design job." }
            verdict: { type: string, enum: [GO, NO-GO, none] }
            selection_seq: { type: [integer, "null"], description: "Automatic: the selection in force then (null: the latest version, none selected)." }
            error: { type: string }
            created_at: { type: string, format: date-time }
            statistical:
              description: "Automatic and selection kinds: the statistical check of the same table on the same balloon (a ProtectionSummary), `{state: pending}` while a GO is waiting for it, null when it does not apply (NO-GO already, no limits, the check switched off)."
              oneOf:
                - { $ref: "#/components/schemas/ProtectionSummary" }
                - { type: object, properties: { state: { type: string, enum: [pending] } } }
                - { type: "null" }
            combined_verdict: { type: string, enum: [GO, NO-GO, PENDING, none], description: "Automatic and selection kinds: GO only when `verdict` and the statistical check are both GO; PENDING while the statistical one is not stored yet." }
    ProtectionSummary:
      type: object
      properties:
        state: { type: string, enum: [done] }
        id: { type: string, format: uuid }
        url: { type: string }
        plot_url: { type: string, description: "Its plot (GET, image/svg+xml)." }
        version: { type: integer }
        chi_table_sha256: { type: string }
        balloon_id: { type: string }
        verdict: { type: string, enum: [GO, NO-GO] }
        seed: { type: integer, description: "u64: SHA-256 of launch, table hash and balloon id (docs/MODEL.md §10)." }
        spec: { type: object, description: "draws, seed, month, hours, percentile, decorrelation_time_h, correlation_length_m." }
        rho_t: { type: number }
        failed: { type: array, items: { type: string } }
        indicators:
          type: array
          items:
            type: object
            properties:
              indicator: { type: string }
              limit: { type: number }
              p50: { type: [number, "null"] }
              p99: { type: [number, "null"] }
              p99_865: { type: [number, "null"] }
              at_percentile: { type: [number, "null"], description: "The spec's percentile: what the verdict judges." }
              over_limit: { type: integer }
              fraction_over_limit: { type: number }
              within_limit: { type: boolean }
        wind_change_rms_m_s: { type: [object, "null"] }
        draws_without_flight: { type: integer }
        created_at: { type: string, format: date-time }
    Assessment:
      type: object
      properties:
        id: { type: string, format: uuid, description: "The stored assessment (GET url)." }
        url: { type: string }
        kind: { type: string, enum: [posted, automatic, selection], description: "`posted` for POST …/assessments; the stored ones of the other kinds (StoredAssessment) share this shape." }
        launch: { type: string }
        version: { type: integer }
        chi_table_sha256: { type: string }
        designed_on_balloon_id: { type: string }
        balloon_id: { type: string }
        plot_url: { type: string, description: "The assessment's plot (GET, image/svg+xml), by the assessment's own id, drawn from what is stored with it. Absent when the table could not be flown." }
        peaks:
          type: object
          properties:
            alpha_deg: { $ref: "#/components/schemas/Peak" }
            beta_deg: { $ref: "#/components/schemas/Peak" }
            alpha_total_deg: { $ref: "#/components/schemas/Peak" }
            dynamic_pressure_pa: { $ref: "#/components/schemas/Peak" }
            q_alpha_total_pa_deg: { $ref: "#/components/schemas/Peak" }
        load_verdict: { $ref: "#/components/schemas/LoadVerdict" }
        separation: { type: object }
        separation_errors: { type: object }
        cost: { type: number }
        events: { type: array, items: { type: object } }
        engine_out: { type: [object, "null"], description: "With engine_out_s: {since_liftoff_s, delta_altitude_ft, table (modified), coefficients}; null without." }
        engine_out_fit: { type: [object, "null"], description: "With fit=ID: {id, url, version, chi_table_sha256}." }
        environment_provenance: { type: object }
        history: { type: array, items: { type: object } }
