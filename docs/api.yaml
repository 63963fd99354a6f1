openapi: 3.0.3
info:
  title: Yafrid server API
  version: "1"
  description: |
    The HTTP/1.1 + JSON API of a Yafrid server. Errors are JSON objects
    {"error": {"code": "...", "message": "..."}} whose message says what was wrong.
    Who may call an operation is its x-access: public (anyone); user (anyone signed in); client
    (clients, for their own projects, and administrators); provider user (provider accounts, for
    their own machines, and administrators); administrator; provider machine (a registered
    machine with its own token). Users send "Authorization: Bearer TOKEN" (an API token from
    POST /api/v1/login or POST /api/v1/tokens), or the web session's cookie together with the
    header X-CSRF-Token on requests that change anything. Provider machines send the token their
    registration returned; unit and blob endpoints also take "X-Provider-Id". Another client's
    project answers 404, as if it did not exist. tests/server/grid_server_test.cpp keeps this
    file and the server's route table in step, x-access included.
    Any request may also be answered 413 (a body over --max-request-bytes, or --max-upload-bytes
    on the upload routes, blobs and results), 431 (a header over 64 KiB), 408 (a body arriving
    slower than --min-body-rate) or 503 (over --max-connections or
    --max-connections-per-address; Retry-After says when to come back). A server on a public
    address speaks HTTPS (--tls-cert, --tls-key).
servers:
  - url: http://127.0.0.1:8080
components:
  schemas:
    Error:
      type: object
      properties:
        error:
          type: object
          properties:
            code: {type: string}
            message: {type: string}
    Settings:
      type: object
      properties:
        width: {type: integer, minimum: 1, maximum: 16384, default: 512}
        height: {type: integer, minimum: 1, maximum: 16384, default: 512}
        spp: {type: integer, minimum: 1, default: 16}
        light_samples: {type: integer, minimum: 0, default: 1}
        max_depth: {type: integer, minimum: 0, default: 8}
        photons:
          type: integer
          minimum: 0
          maximum: 100000000
          default: 0
          description: >
            caustic photons shot from the lights per frame (0 = none: caustics are path traced);
            every provider builds the same map from them, so tiles stay bit-identical
        photon_radius:
          type: number
          minimum: 0
          default: 0
          description: radius of the photon density estimate, scene units (0 = automatic)
        pixel_filter:
          type: string
          enum: [splat, importance]
          default: splat
          description: >
            how samples become pixels, both with a 3-pixel Blackman-Harris window. splat: each
            sample counts in the 3x3 pixels around it (a pixel is the weighted mean of its
            neighbourhood's samples; about 2.3 times less relMSE in the Cornell box at the same
            samples). importance: each sample falls as the window says and counts in its own
            pixel only (independent noise per pixel).
        edge_sums:
          type: boolean
          default: true
          description: >
            splatted tiles without blend bands trace only their own pixels and hand in, after
            their pixels, the fixed-point sums their samples gave the pixels at their edges and
            the ring around them (zigzag LEB128 varints, four per pixel: light R, G, B and
            weight, in 2^-32 units); the server adds every tile's into those pixels. false: each
            tile traces the ring of one pixel around it too and hands in pixels only (projects
            made before edge sums). The same pixels either way.
        seed: {type: integer, minimum: 0}
        frame_first: {type: integer, minimum: 0, default: 0}
        frame_last: {type: integer, minimum: 0, default: 0}
        fps: {type: number, default: 24}
        workunit: {type: integer, description: "tile size in pixels; 0 = whole frames", default: 128}
        overlap: {type: integer, minimum: 0, default: 0}
        priority: {type: integer, default: 0}
        camera:
          type: string
          description: a camera's name, or "#N" for the scene's Nth camera (unnamed ones too); empty = the first
        view:
          type: object
          description: an explicit pinhole view instead of a camera (not with camera)
          required: [from, at]
          properties:
            from: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
            at: {type: array, items: {type: number}, minItems: 3, maxItems: 3}
            up: {type: array, items: {type: number}, minItems: 3, maxItems: 3, default: [0, 1, 0]}
            fov: {type: number, description: "vertical field of view, degrees, in (0, 180)", default: 40}
        predicted_cpu_seconds:
          type: number
          description: MAgArRO's cost prediction made before the first pixel (0 = none)
        partition:
          type: string
          enum: [uniform, magarro]
          default: uniform
          description: >
            magarro: a provider first runs an analysis unit (a quarter-size pre-render that
            measures every pixel's cost); the server's Analyst partitions the frame from it in
            three levels, tunes each task with the fuzzy rules and auctions the tasks among agents.
        optimization:
          type: string
          enum: [none, very-small, small, normal, big, very-big]
          default: none
          description: MAgArRO's optimization level (none renders exactly as without MAgArRO)
        predicted_wall_seconds:
          type: number
          description: the Analyst's finish-time prediction, seconds from the plan to the last task
        predicted_providers: {type: integer, description: providers online when it was made}
        quote:
          type: boolean
          default: false
          description: >
            MAgArRO only (partition magarro): run the analysis unit, predict every optimization
            level into quotes, render nothing (no tiles, no photon pass); the project ends quoted.
        quotes:
          type: array
          description: set by the server for a quote, one entry per level, none first
          items:
            type: object
            properties:
              level: {type: string, enum: [none, very-small, small, normal, big, very-big]}
              predicted_cpu_seconds: {type: number}
              predicted_wall_seconds: {type: number, description: "on the providers online; 0 = none online"}
              tasks: {type: integer, description: tasks per frame}
        deadline_seconds:
          type: number
          minimum: 0
          default: 0
          description: >
            MAgArRO only: the best image that finishes this many seconds after submission. The
            Analyst chooses the level and samples per pixel from its prediction on the providers
            online and writes them into optimization and spp; 0 = no deadline.
        requested_spp: {type: integer, description: "set by the server for a deadline: the spp asked for"}
        requested_optimization: {type: string, description: "set by the server for a deadline: the level asked for"}
        plan_seconds: {type: number, description: "set by the server for a deadline: when it planned, seconds after submission"}
        replans: {type: integer, description: "set by the server: how often a deadline's queued tasks were re-planned as providers came and went"}
        replan_finish_seconds: {type: number, description: "set by the server: the predicted finish after the last re-plan, seconds after submission"}
    SceneManifest:
      type: object
      required: [entry, files]
      properties:
        entry: {type: string, description: "the scene file, e.g. scene.gltf"}
        files:
          type: object
          description: "relative path -> SHA-256 of an uploaded blob (includes entry)"
          additionalProperties: {type: string}
    Project:
      type: object
      properties:
        id: {type: string}
        name: {type: string}
        state: {type: string, enum: [queued, rendering, composing, done, failed, cancelled, quoted]}
        priority: {type: integer}
        error: {type: string}
        settings: {$ref: "#/components/schemas/Settings"}
        units_total: {type: integer}
        units_done: {type: integer}
        units_leased: {type: integer}
        cpu_seconds: {type: number}
        wall_seconds: {type: number}
        speedup: {type: number}
        phase: {type: string, description: "analysis while MAgArRO's analysis unit runs, else the state"}
        analysis_seconds: {type: number, description: "MAgArRO's analysis unit, lease to result"}
        analysis_cpu_seconds: {type: number, description: "the analysis unit's CPU time (not in cpu_seconds)"}
        photon_seconds: {type: number, description: "the photon units' render time, all frames (their CPU is in cpu_seconds)"}
        render_wall_seconds: {type: number, description: first render lease to last render result}
        results: {type: array, items: {type: object}}
        warnings:
          type: array
          items: {type: string}
          description: >
            In the answer to POST /api/v1/projects only, when there are any: what the scene's
            importer skipped (e.g. "scene.gltf: meshes[0].primitives[1] (mesh 'wire'): LINES
            skipped (only triangles are rendered)")
    WorkAssignment:
      type: object
      properties:
        unit_id: {type: integer}
        project_id: {type: string}
        lease: {type: string}
        deadline_ms: {type: integer}
        lease_seconds: {type: integer}
        manifest_hash: {type: string}
        scene: {$ref: "#/components/schemas/SceneManifest"}
        settings: {$ref: "#/components/schemas/Settings"}
        frame: {type: integer}
        region: {type: array, items: {type: integer}, minItems: 4, maxItems: 4}
        kind:
          type: string
          enum: [render, analysis, photons]
          description: >
            analysis: render region of the reduced frame in settings and upload the cost image
            (R = microseconds of thread CPU per pixel, G = rays, B = relative sample variance).
            photons: build the frame's caustic photon map with settings (photons, photon_radius,
            seed, max_depth) and upload its bytes (docs/photons.md); the frame's render units
            are handed out once it is done.
        tuning:
          allOf: [{$ref: "#/components/schemas/TaskTuning"}]
          nullable: true
        photon_map:
          type: string
          description: >
            A render unit of a frame with photons: the SHA-256 of the frame's photon map (GET
            /api/v1/blobs/{hash}), to render with instead of building one; empty otherwise
        edge_sums:
          type: boolean
          default: false
          description: >
            A render unit that traces only its own pixels and uploads, after its float32 RGB
            pixels, its edge sums (Settings.edge_sums): the server refuses a result without them
            (or with them where they were not asked for), naming what is wrong.
          description: MAgArRO's tasks; null otherwise
    TaskTuning:
      type: object
      description: >
        MAgArRO: the fuzzy rules' inputs for a task and what the plan made of them, so that an
        agent with its own rule base can tune it again (only tasks with a band) and re-estimate it
      required: [level, complexity, size, user_light_samples, user_max_depth]
      properties:
        level: {type: string, enum: [none, very-small, small, normal, big, very-big]}
        complexity: {type: number, minimum: 0, maximum: 1}
        size: {type: number, minimum: 0, maximum: 1}
        neighbours: {type: number, minimum: 0, maximum: 1}
        user_light_samples: {type: integer, minimum: 0, maximum: 1024}
        user_max_depth: {type: integer, minimum: 0, maximum: 1024}
        band: {type: integer, minimum: 0, description: blend band in pixels}
        rays_per_path: {type: number, minimum: 0}
        predicted_cpu_seconds: {type: number, minimum: 0}
    UnitParams:
      type: object
      description: a unit's planned parameters; where set they replace the project's
      properties:
        light_samples: {type: integer, minimum: 0, maximum: 1024}
        max_depth: {type: integer, minimum: 0, maximum: 1024}
        tuning: {$ref: "#/components/schemas/TaskTuning"}
    UsedParams:
      type: object
      description: what a provider rendered a unit with (header X-Render-Params of a result)
      required: [spp, light_samples, max_depth]
      properties:
        spp: {type: integer, minimum: 1}
        light_samples: {type: integer, minimum: 0, maximum: 1024}
        max_depth: {type: integer, minimum: 0, maximum: 1024}
        threads: {type: integer, minimum: 0}
    ProviderRegistration:
      type: object
      properties:
        name: {type: string, maxLength: 128}
        threads: {type: integer, minimum: 0}
        speed: {type: number, minimum: 0, description: benchmark Mpaths/s}
        bids: {type: boolean, default: false, description: "an agent: on the blackboard from the start"}
        build:
          type: string
          maxLength: 128
          description: "the engine build (version and binary hash): results are compared only within one build (docs/validation.md)"
    Unit:
      type: object
      properties:
        id: {type: integer}
        frame: {type: integer}
        region: {type: array, items: {type: integer}, minItems: 4, maxItems: 4}
        core: {type: array, items: {type: integer}, minItems: 4, maxItems: 4}
        state: {type: string, enum: [queued, leased, done, failed]}
        attempts: {type: integer}
        provider_id: {type: string}
        render_seconds: {type: number}
        cpu_seconds: {type: number}
        params: {$ref: "#/components/schemas/UnitParams"}
        used:
          allOf: [{$ref: "#/components/schemas/UsedParams"}]
          nullable: true
        error: {type: string}
        kind: {type: string, enum: [render, analysis, photons]}
        scheduling: {type: string, enum: [queue, auction]}
        work: {type: number}
        leased_ms: {type: integer}
        finished_ms: {type: integer}
    CallForProposals:
      type: object
      properties:
        round: {type: integer}
        deadline_ms: {type: integer}
        window_ms: {type: integer, description: milliseconds left to bid}
        tasks:
          type: array
          items:
            type: object
            properties:
              unit_id: {type: integer}
              project_id: {type: string}
              work: {type: number, description: estimated benchmark Mpaths at the planned parameters}
              pixels: {type: integer}
              params: {$ref: "#/components/schemas/UnitParams"}
        awards: {type: array, items: {type: integer}, description: units this agent has won and not started}
paths:
  /:
    get:
      summary: >
        The web interface (Yafrid-WEB): one page that routes by the URL's fragment
        (#/projects/ID). Served from the server's web folder (share/yafrid/web, or --web) with
        ETag and Cache-Control no-cache, and a Content-Security-Policy that allows only this
        origin.
      x-access: public
      responses:
        "200": {description: HTML}
        "304": {description: the browser's copy (If-None-Match) is current}
        "404": {description: the server has no web interface installed}
  /app/{file}:
    get:
      summary: A file of the web interface (its scripts, style sheet, icons), with its media type
      x-access: public
      responses:
        "200": {description: the file}
        "304": {description: the browser's copy (If-None-Match) is current}
        "404": {description: no such file}
  /api/v1/events:
    get:
      summary: >
        Server-sent events (text/event-stream) of the projects the caller sees: first one
        "projects" event with all of them, then {"changed": [project...], "removed": [id...]}
        whenever they change; "signed-out" when the session or token ends. The stream ends after
        ?seconds= (at most, and by default, 300); the browser's EventSource reconnects by itself.
      parameters:
        - {name: seconds, in: query, schema: {type: integer, minimum: 1, maximum: 300}}
      x-access: user
      responses:
        "200": {description: text/event-stream}
        "400": {description: seconds out of range}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
        "429": {description: too many streams open for this user (16) or on the server}
  /api/v1/health:
    get:
      summary: Liveness, and whether the database answers
      x-access: public
      responses:
        "200": {description: "{\"status\": \"ok\", \"database\": {\"engine\": \"sqlite\" or \"postgresql\", \"ok\": true, \"reconnects\": N}} (reconnects: lost PostgreSQL connections opened again since the start)"}
        "503": {description: "{\"status\": \"degraded\", \"database\": {..., \"ok\": false, \"error\": \"the database does not answer\"}}: the server keeps trying (the details are in its log)"}
  /api/v1/blobs/{hash}:
    put:
      summary: Upload a blob to the pool; the path's hash must be the body's SHA-256
      x-access: client
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "201": {description: stored}
        "400": {description: checksum mismatch or bad hash}
    get:
      summary: >
        Download a blob (its hash is checked on read): only a file of the scene of the unit this
        machine holds now (send X-Provider-Id)
      x-access: provider machine
      responses:
        "401": {description: "no 'Authorization: Bearer TOKEN' (the machine's token from its registration)"}
        "403": {description: "the token is not this provider machine's, or its owner's account is disabled"}
        "200": {description: the bytes}
        "404": {description: "not in the pool, or not a file of the unit this machine holds"}
  /api/v1/blobs/missing:
    post:
      summary: Which of these hashes the pool lacks
      requestBody:
        content:
          application/json:
            schema: {type: object, properties: {hashes: {type: array, items: {type: string}}}}
      x-access: client
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "200": {description: "{\"missing\": [...]}"}
  /api/v1/projects:
    post:
      summary: Create a project from an uploaded scene; the scene is parsed once here
      requestBody:
        content:
          application/json:
            schema:
              type: object
              properties:
                name: {type: string}
                group: {type: string, description: "a render group's id: only its provider members render it"}
                scene: {$ref: "#/components/schemas/SceneManifest"}
                settings: {$ref: "#/components/schemas/Settings"}
                units:
                  type: array
                  description: >-
                    Optional task plan (MAgArRO): cores must tile the frame exactly; each task
                    renders its region (core plus blend band) with its own light samples and
                    depth. Without it the server cuts uniform tiles of settings.workunit.
                  items:
                    type: object
                    required: [core]
                    properties:
                      core: {type: array, items: {type: integer}, minItems: 4, maxItems: 4}
                      region: {type: array, items: {type: integer}, minItems: 4, maxItems: 4}
                      light_samples: {type: integer}
                      max_depth: {type: integer}
      x-access: client
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "201": {description: created, content: {application/json: {schema: {$ref: "#/components/schemas/Project"}}}}
        "400": {description: "bad request, missing blobs, JSON nested too deep, or a project over the server's limits (work units, paths: the limit named)"}
        "422": {description: "the scene does not load (the engine's message: malformed, nested too deep, coordinates beyond 1e15)"}
        "429": {description: "over a per-client limit: open projects (--max-open-projects-per-client) or work units not done (--max-queued-units-per-client)"}
    get:
      summary: >
        List projects (an administrator's: all; a client's: its own and its groups'), a page at a
        time, by creation; each project's figures (units by state, CPU, spans) are kept per
        project, so a page costs one query whatever the projects' sizes. A project of more than
        4,096 units has units_pending: those not stored yet, added as the queue needs them
      parameters:
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 10000, default: 10000}}
        - {name: after, in: query, description: "the projects after this project id (the previous page's next_after)", schema: {type: string}}
      x-access: client
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "200": {description: "{\"projects\": [Project], \"next_after\"}: next_after is absent on the last page"}
        "400": {description: "limit is not an integer in 1..10000"}
        "404": {description: "after names no project (deleted: list from the first page again)"}
  /api/v1/projects/{id}:
    get:
      summary: A project with progress and statistics
      x-access: client
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "200": {description: Project}
        "404": {description: no such project}
    delete:
      summary: Delete a project (and stop it); it is gone at once for every request, its units are deleted in the background, 5,000 per job
      x-access: client
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "404": {description: no such project (or one already deleted)}
        "200": {description: deleted}
  /api/v1/projects/{id}/units:
    get:
      summary: Per-work-unit statistics (time, provider, parameters), a page at a time, by unit id
      x-access: client
      parameters:
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 10000, default: 10000}}
        - {name: after, in: query, description: "the units after this unit id (the previous page's next_after)", schema: {type: integer, minimum: 0, default: 0}}
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "200": {description: "{\"units\": [Unit], \"next_after\": ID}: next_after is absent on the last page"}
        "400": {description: limit or after out of range}
  /api/v1/projects/{id}/scene:
    get:
      summary: >
        The project's scene: {"entry", "files": {"path": "sha256"}}, the manifest it was submitted
        with (to submit it again with other settings; the files are in the pool already)
      x-access: client
      responses:
        "200": {description: "{\"entry\", \"files\"}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "404": {description: no such project}
  /api/v1/projects/{id}/units/{unit}/image:
    get:
      summary: A finished render unit's pixels (its region, overlap band included) as PNG
      x-access: client
      responses:
        "200": {description: PNG}
        "400": {description: unit is not a positive integer}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "404": {description: no such project, no such unit of it, or the unit is the analysis}
        "409": {description: the unit has not finished}
  /api/v1/projects/{id}/events:
    get:
      summary: >
        Server-sent events (text/event-stream) of one project: "project" (its figures, as GET
        /api/v1/projects/{id}) and "units" ({"units": [unit...]}, those that changed; the first
        has all) whenever they change; "gone" when it is deleted or the caller may no longer see
        it; "signed-out" when the session ends. Ends after ?seconds= (at most, and by default,
        300); the browser's EventSource reconnects by itself.
      parameters:
        - {name: seconds, in: query, schema: {type: integer, minimum: 1, maximum: 300}}
      x-access: client
      responses:
        "200": {description: text/event-stream}
        "400": {description: seconds out of range}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "404": {description: no such project}
        "429": {description: too many streams open for this user (16) or on the server}
  /api/v1/projects/{id}/analysis:
    get:
      summary: >
        The paper's Figure 5: the importance map measured by the project's analysis unit, at the
        frame's size, with the Analyst's partition (the tasks' cores) drawn in orange
      x-access: client
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "200": {description: PNG}
        "404": {description: no such project, or it was not submitted with partition magarro}
        "409": {description: the analysis unit has not finished}
  /api/v1/projects/{id}/cancel:
    post:
      summary: Cancel a project
      x-access: client
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "200": {description: cancelled}
        "409": {description: already final}
  /api/v1/projects/{id}/result:
    get:
      summary: A finished frame as PNG or EXR
      parameters:
        - {name: format, in: query, schema: {type: string, enum: [png, exr]}}
        - {name: frame, in: query, schema: {type: integer}}
      x-access: client
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "200": {description: image bytes}
        "409": {description: not done yet}
  /api/v1/projects/{id}/difference:
    get:
      summary: >
        The paper's Figure 7 f: a finished optimized render's frame against the newest finished
        project the caller may see with the same scene and settings at optimization level none.
        JSON (default) gives the figures of the displayed (clamped sRGB) values; png the picture
        of |a - b| times scale (a PNG value of 255 is a difference of 1 / scale or more). Computed
        on the server's intake thread.
      parameters:
        - {name: format, in: query, schema: {type: string, enum: [json, png]}}
        - {name: frame, in: query, schema: {type: integer}}
      x-access: client
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "200":
          description: PNG, or the figures
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: string}
                  reference: {type: string, description: the project rendered at level none}
                  frame: {type: integer}
                  psnr_db: {type: [number, "null"], description: null when the frames are equal}
                  rel_mse: {type: number}
                  max_abs: {type: number}
                  scale: {type: number}
        "400": {description: a bad format or frame}
        "404": {description: "no such project, or no finished render of its scene and settings at level none"}
        "409": {description: not done yet, or rendered at level none itself}
        "422": {description: the frame is too large to compare on the server (over 2^24 pixels)}
  /api/v1/providers:
    post:
      summary: >
        Register a provider machine of the caller's account (the Identifier creates its
        controller: an id and a token for the machine's own calls)
      requestBody:
        content:
          application/json:
            schema: {$ref: "#/components/schemas/ProviderRegistration"}
      x-access: provider user
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than provider or administrator, a session request without its X-CSRF-Token, a build older than --min-provider-version, or an account with --max-convicted-machines machines caught lying"}
        "201": {description: "{\"id\", \"token\", \"lease_seconds\"}"}
        "429": {description: "too many new machines this hour from this account or address (--registrations-per-hour)"}
    get:
      summary: >
        Provider machines with state (idle, busy, offline, blocked), figures, build, trust
        (agreed and disagreed validation copies) and what a busy one renders now ("rendering":
        {"unit_id", "project_id"}, or null): every machine for an administrator, a provider
        account's own machines; a page at a time by registration (one query a page)
      parameters:
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 10000, default: 10000}}
        - {name: after, in: query, description: "the machines after this machine id (the previous page's next_after)", schema: {type: string}}
      x-access: provider user
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than provider or administrator, or a session request without its X-CSRF-Token"}
        "200": {description: "{\"providers\": [...], \"next_after\"}: next_after is absent on the last page"}
        "400": {description: "limit is not an integer in 1..10000"}
        "404": {description: "after names no machine"}
  /api/v1/providers/{id}/heartbeat:
    post:
      summary: Heartbeat; renews the lease of the unit being rendered
      x-access: provider machine
      responses:
        "401": {description: "no 'Authorization: Bearer TOKEN' (the machine's token from its registration)"}
        "403": {description: "the token is not this provider machine's, or its owner's account is disabled"}
        "200": {description: "{\"ok\": true, \"lease_valid\": bool}"}
  /api/v1/providers/{id}/work:
    post:
      summary: Ask for a work unit (long poll up to ?wait= seconds, capped by --poll-seconds; each poll ends at a random moment in the last quarter of its wait)
      parameters:
        - {name: wait, in: query, schema: {type: integer}}
        - {name: count, in: query, schema: {type: integer, minimum: 0, maximum: 64, default: 0}, description: "1 to 64: up to that many units at once, answered {\"units\": [WorkAssignment, ...]} (the first as without it: awards, then the queue, then open auction tasks; the others from the queue, leased in one transaction); an empty list after the wait when there is none. For machines that take small units: return them with POST /api/v1/providers/{id}/results."}
      x-access: provider machine
      responses:
        "401": {description: "no 'Authorization: Bearer TOKEN' (the machine's token from its registration)"}
        "403": {description: "the token is not this provider machine's, or its owner's account is disabled"}
        "200": {description: "WorkAssignment; with ?count= {\"units\": [WorkAssignment, ...]}"}
        "204": {description: "no work within the wait (without ?count=)"}
        "400": {description: "wait or count out of range"}
  /api/v1/providers/{id}/results:
    post:
      summary: >
        Several results at once (1 to 64), recorded in one transaction, and the machine's next
        units in the answer. The body is one line of JSON, {"results": [{"unit": ID, "size":
        BYTES, "checksum": SHA-256, "render_seconds": S, "cpu_seconds": S, "photon_map":
        SHA-256, "render_params": {...}}, ...]} (unit, size and checksum required; the others
        what PUT /api/v1/units/{id}/result's headers say), a newline, then each result's bytes in
        that order. Each result is checked as that route checks it; one that is refused does not
        stop the others.
      parameters:
        - {name: next, in: query, schema: {type: integer, minimum: 0, maximum: 64, default: 0}, description: "lease up to this many next units to the machine and give them in the answer (as POST /api/v1/providers/{id}/work?count= would, without waiting)"}
      x-access: provider machine
      responses:
        "401": {description: "no 'Authorization: Bearer TOKEN' (the machine's token from its registration)"}
        "403": {description: "the token is not this provider machine's, or its owner's account is disabled"}
        "200": {description: "{\"results\": [{\"unit\", \"status\": \"accepted\" | \"duplicate\" | \"error\", \"error\": {\"code\", \"message\"} (an error's, as the single upload would answer it)}] in the body's order, \"next\": [WorkAssignment, ...] (empty when there is none now, or without ?next=)}. If the transaction's commit fails, every result has that error and no unit is leased."}
        "400": {description: "the body is not a batch: no first line of JSON, no \"results\" array, more than 64 results, a result without unit, size or checksum, a unit twice, or sizes that do not add up to the bytes after the first line (which result and field); or next out of range"}
  /api/v1/providers/{id}/cfp:
    post:
      summary: >
        MAgArRO agents: wait (long poll up to ?wait= seconds) for a call for proposals on the
        blackboard. Asking subscribes the agent to the auctions.
      parameters:
        - {name: wait, in: query, schema: {type: integer}}
      x-access: provider machine
      responses:
        "401": {description: "no 'Authorization: Bearer TOKEN' (the machine's token from its registration)"}
        "403": {description: "the token is not this provider machine's, or its owner's account is disabled"}
        "200": {description: CallForProposals}
        "204": {description: no round for this agent within the wait}
  /api/v1/providers/{id}/bids:
    post:
      summary: >
        Bid in the open round: for each task the expected duration, and ready_s, the agent's
        backlog. The round closes when every agent with room has bid or its window ends; each task
        goes to the earliest expected finish (backlog + tasks won in the round + duration).
      requestBody:
        content:
          application/json:
            schema:
              type: object
              required: [round, bids]
              properties:
                round: {type: integer, minimum: 1}
                ready_s: {type: number, minimum: 0}
                bids:
                  type: array
                  maxItems: 100000
                  items:
                    type: object
                    required: [unit_id, duration_s]
                    properties:
                      unit_id: {type: integer, minimum: 1}
                      duration_s: {type: number, minimum: 0}
      x-access: provider machine
      responses:
        "401": {description: "no 'Authorization: Bearer TOKEN' (the machine's token from its registration)"}
        "403": {description: "the token is not this provider machine's, or its owner's account is disabled"}
        "200": {description: "{\"accepted\": true, \"awards\": [unit ids won, not started]}"}
        "400": {description: "a field out of range or of the wrong type (named), or a bid for a unit not in the round"}
        "409": {description: the round is closed (late bids lose)}
  /api/v1/providers/{id}/leave:
    post:
      summary: A provider leaves; its leases go back to the queue and its awards to auction
      x-access: provider machine
      responses:
        "401": {description: "no 'Authorization: Bearer TOKEN' (the machine's token from its registration)"}
        "403": {description: "the token is not this provider machine's, or its owner's account is disabled"}
        "200": {description: "{\"released\": N, \"orphaned_awards\": M}"}
  /api/v1/providers/{id}/history:
    get:
      summary: >
        A machine's work by hour over the last ?hours= (default 24, at most 744): units done and
        CPU time per hour, from the units it rendered that are still on record (a deleted
        project's go with it). Its owner's or an administrator's; another account's machine is
        not found.
      parameters:
        - {name: hours, in: query, schema: {type: integer, minimum: 1, maximum: 744, default: 24}}
      x-access: provider user
      responses:
        "200": {description: "{\"id\", \"bucket_ms\": 3600000, \"buckets\": [{\"t_ms\", \"units_done\", \"cpu_seconds\"}]}"}
        "400": {description: hours out of range}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than provider or administrator, or a session request without its X-CSRF-Token"}
        "404": {description: no such machine of the caller's}
  /api/v1/providers/{id}/unblock:
    post:
      summary: Clear the block of a machine caught with a wrong result; it takes work again, checked on every unit until it has agreed again (its disagreements stay on record)
      x-access: administrator
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "not an administrator, or a session request without its X-CSRF-Token"}
        "200": {description: "{\"id\": ID, \"blocked\": false}"}
        "404": {description: no such provider machine}
        "409": {description: the machine is not blocked}
  /api/v1/units/{id}/result:
    put:
      summary: Upload a rendered tile (float32 RGB, then its edge sums where the assignment asked for them), an analysis cost image or a photon map; idempotent
      parameters:
        - {name: X-Checksum, in: header, required: true, schema: {type: string}}
        - {name: X-Render-Seconds, in: header, schema: {type: number}}
        - {name: X-Cpu-Seconds, in: header, schema: {type: number}}
        - {name: X-Render-Params, in: header, schema: {type: string}}
        - {name: X-Photon-Map, in: header, schema: {type: string}, description: "a tile of a frame with photons: the SHA-256 of the photon map it was rendered with"}
        - {name: next, in: query, schema: {type: integer, enum: [0, 1], default: 0}, description: "1: lease the machine its next unit and give it in the answer, as POST /api/v1/providers/{id}/work?wait=0 would (one request a unit instead of two)"}
      x-access: provider machine
      responses:
        "401": {description: "no 'Authorization: Bearer TOKEN' (the machine's token from its registration)"}
        "403": {description: "the token is not this provider machine's, or its owner's account is disabled"}
        "200": {description: "{\"status\": \"accepted\" | \"duplicate\"}; with ?next=1 also \"next\": the next work assignment (leased to the machine) or null when there is none now (then long-poll the work route). The result is stored either way."}
        "400": {description: "checksum or size mismatch, a pixel that is NaN or infinite (named), or a photon map that is malformed or made with other settings (what is wrong)"}
        "409": {description: "the unit was never leased to this provider, or its tile was rendered with a photon map that is not the frame's (one found wrong and made again)"}
  /api/v1/units/{id}/fail:
    post:
      summary: Report that a unit failed on this provider
      x-access: provider machine
      responses:
        "401": {description: "no 'Authorization: Bearer TOKEN' (the machine's token from its registration)"}
        "403": {description: "the token is not this provider machine's, or its owner's account is disabled"}
        "200": {description: "{\"outcome\": \"requeued\" | \"provider_blocklisted\" | \"project_failed\" | \"stale\"}"}
  /api/v1/blackboard:
    get:
      summary: >
        MAgArRO's blackboard: the subscribed agents (last seen, the tasks they have won and not
        started, whether they bid in the open round), the open round and the tasks waiting for one
      x-access: user
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
        "200": {description: "{\"agents\": [...], \"round\": {...} | null, \"open\": [unit ids]}"}
  /metrics:
    get:
      summary: >
        The server's figures in the Prometheus text format (0.0.4), for an administrator's token
        (docs/metrics.md): units, projects and providers by state, the queue, long polls waiting,
        leases granted and expired, results by outcome, failures, validation comparisons and
        disagreements, the pool's blobs and bytes, whether the database answers and its
        reconnections, and latency histograms per route and per store operation
      x-access: administrator
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than administrator, or a session request without its X-CSRF-Token"}
        "200": {description: "text/plain; version=0.0.4"}
  /api/v1/system:
    get:
      summary: System statistics (providers by state, queue length, validation checks and disagreements)
      x-access: user
      responses:
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
        "200": {description: figures}
  /api/v1/system/history:
    get:
      summary: >
        The system's figures over time, one sample every --stats-seconds (60 by default, kept 7
        days): levels at the sample's time (providers online and busy, projects queued and
        rendering, units queued and leased) and counts over the interval it ends (units done,
        lease expiries, validation failures)
      parameters:
        - {name: minutes, in: query, schema: {type: integer, minimum: 1, maximum: 10080, default: 60}}
      x-access: user
      responses:
        "200": {description: "{\"interval_ms\", \"samples\": [{\"t_ms\", \"providers_online\", \"providers_busy\", \"projects_queued\", \"projects_rendering\", \"units_queued\", \"units_leased\", \"units_done\", \"lease_expiries\", \"validation_failures\"}]}"}
        "400": {description: minutes out of range}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
  /api/v1/login:
    post:
      summary: >
        Sign in with name and password. Gives an API token (shown once), or with "session": true
        a web session: the cookie yafrid_session (HttpOnly, SameSite=Strict) and a CSRF token to
        send as X-CSRF-Token with every request that changes anything
      requestBody:
        content:
          application/json:
            schema:
              type: object
              required: [name, password]
              properties:
                name: {type: string, maxLength: 64}
                password: {type: string, maxLength: 1024}
                session: {type: boolean, default: false}
                label: {type: string, maxLength: 200}
      x-access: public
      responses:
        "200": {description: "{\"user\", \"token_id\", \"expires_ms\", \"token\" | \"csrf_token\"}"}
        "400": {description: a field missing or of the wrong type (named)}
        "401": {description: "wrong user name or password (the same answer for an unknown name and a disabled account)"}
        "429": {description: "too many sign-in attempts from this address or for this name (10 a minute), or too many at once (each costs an Argon2id computation)"}
  /api/v1/logout:
    post:
      summary: Revoke the token or session of this request
      x-access: user
      responses:
        "200": {description: "{\"signed_out\": true}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
  /api/v1/me:
    patch:
      summary: "The caller's settings: public_work (false: a provider account's machines take only its groups' projects)"
      requestBody:
        content:
          application/json:
            schema: {type: object, required: [public_work], properties: {public_work: {type: boolean}}}
      x-access: user
      responses:
        "200": {description: User}
        "400": {description: public_work missing or not a boolean}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
    get:
      summary: The signed-in user
      x-access: user
      responses:
        "200": {description: "{\"id\", \"name\", \"role\", \"disabled\", \"has_password\", \"created_ms\"}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
  /api/v1/me/password:
    post:
      summary: >
        The caller's new password, given its current one (limited like sign-ins). Every other
        token and session of the user is revoked; the one this request came with stays.
      requestBody:
        content:
          application/json:
            schema: {type: object, required: [current_password, password], properties: {current_password: {type: string}, password: {type: string, minLength: 8, maxLength: 1024}}}
      x-access: user
      responses:
        "200": {description: "{\"changed\": true}"}
        "400": {description: "a field missing, the current password wrong (current_password: ...), or the new one too short (password: ...)"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
        "409": {description: the account signs in with tokens only}
        "429": {description: too many attempts in the last minute}
  /api/v1/groups:
    post:
      summary: A new render group owned by the caller (its projects go only to its provider members)
      requestBody:
        content:
          application/json:
            schema: {type: object, required: [name], properties: {name: {type: string, maxLength: 64}}}
      x-access: client
      responses:
        "201": {description: "{\"id\", \"name\", \"owner_id\", \"created_ms\"}"}
        "400": {description: a bad name (named)}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a role other than client or administrator, or a session request without its X-CSRF-Token"}
        "409": {description: the name is taken}
    get:
      summary: The groups the caller owns or belongs to, with their members (the owner sees invitations and requests)
      x-access: user
      responses:
        "200": {description: "{\"groups\": [{..., \"members\": [{\"user_id\", \"name\", \"role\", \"state\"}]}]}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
  /api/v1/groups/{id}/invite:
    post:
      summary: The owner invites a user by name (one who asked to join is let in)
      requestBody:
        content:
          application/json:
            schema: {type: object, required: [user], properties: {user: {type: string}}}
      x-access: client
      responses:
        "200": {description: "{\"ok\": true}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "not the group's owner (or an administrator), or a session request without its X-CSRF-Token"}
        "404": {description: no such group or user}
  /api/v1/groups/{id}/approve:
    post:
      summary: The owner lets in a user who asked to join
      requestBody:
        content:
          application/json:
            schema: {type: object, required: [user], properties: {user: {type: string}}}
      x-access: client
      responses:
        "200": {description: "{\"ok\": true}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "not the group's owner (or an administrator), or a session request without its X-CSRF-Token"}
        "409": {description: the user has not asked to join}
  /api/v1/groups/{id}/remove:
    post:
      summary: The owner removes a member
      requestBody:
        content:
          application/json:
            schema: {type: object, required: [user], properties: {user: {type: string}}}
      x-access: client
      responses:
        "200": {description: "{\"ok\": true}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "not the group's owner (or an administrator), or a session request without its X-CSRF-Token"}
        "404": {description: not a member}
  /api/v1/groups/{id}/join:
    post:
      summary: Accept an invitation, or ask to join
      x-access: user
      responses:
        "200": {description: "{\"state\": \"active\" | \"requested\"}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
        "404": {description: no such group}
  /api/v1/groups/{id}/leave:
    post:
      summary: Leave a group
      x-access: user
      responses:
        "200": {description: "{\"ok\": true}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
        "404": {description: not a member}
  /api/v1/tokens:
    get:
      summary: The caller's API tokens and sessions (never their secrets)
      x-access: user
      responses:
        "200": {description: "{\"tokens\": [{\"id\", \"label\", \"session\", \"created_ms\", \"expires_ms\", \"current\"}]}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
    post:
      summary: A new API token for the caller (shown once)
      requestBody:
        content:
          application/json:
            schema:
              type: object
              properties:
                label: {type: string, maxLength: 200}
                days: {type: integer, minimum: 1, maximum: 3650, default: 90}
      x-access: user
      responses:
        "201": {description: "{\"id\", \"token\", \"label\", \"expires_ms\", ...}"}
        "400": {description: a field out of range (named)}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
  /api/v1/tokens/{id}:
    delete:
      summary: Revoke one of the caller's tokens or sessions
      x-access: user
      responses:
        "200": {description: "{\"id\", \"revoked\": true}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "a session request without its X-CSRF-Token"}
        "404": {description: the caller has no such token}
  /api/v1/users:
    get:
      summary: Every user
      x-access: administrator
      responses:
        "200": {description: "{\"users\": [User]}"}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "not an administrator, or a session request without its X-CSRF-Token"}
    post:
      summary: Create a user (no password -- an account that signs in only with tokens)
      requestBody:
        content:
          application/json:
            schema:
              type: object
              required: [name, role]
              properties:
                name: {type: string, maxLength: 64, pattern: "^[A-Za-z0-9._-]+$"}
                role: {type: string, enum: [client, provider, administrator]}
                password: {type: string, minLength: 8, maxLength: 1024}
      x-access: administrator
      responses:
        "201": {description: User}
        "400": {description: a field missing, out of range or of the wrong type (named)}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "not an administrator, or a session request without its X-CSRF-Token"}
        "409": {description: the name is taken}
  /api/v1/users/{id}:
    patch:
      summary: >
        Change a user's role, disable or enable it, or reset its password; disabling and a new
        password revoke its tokens and sessions, and a disabled owner's machines get no work
      requestBody:
        content:
          application/json:
            schema:
              type: object
              properties:
                role: {type: string, enum: [client, provider, administrator]}
                disabled: {type: boolean}
                password: {type: string, minLength: 8, maxLength: 1024}
      x-access: administrator
      responses:
        "200": {description: User}
        "400": {description: a field of the wrong type (named)}
        "401": {description: "no valid token or session: sign in (POST /api/v1/login, yafrid login)"}
        "403": {description: "not an administrator, or a session request without its X-CSRF-Token"}
        "404": {description: no such user}
        "409": {description: an administrator disabling itself or dropping its own role}
